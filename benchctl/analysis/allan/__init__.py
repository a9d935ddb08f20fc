"""benchctl.analysis.allan

Overlapping Allan deviation: τ grids, the OADEV kernel, EDF, noise identification, CIs.

Modules: deviation (``allan``, the entry point), core (τ grid, phase, AVAR from the phase), kernel
(the compiled sum of squared second differences), edf (exact EDF, skewness, interval shape),
greenhall (Greenhall's EDF algorithm), gamma (the chi-square likelihood of AVAR points),
mixture (the noise composition behind the intervals), limits (chi-square limits, simultaneous
bands, the ADEV minimum's interval), noise_id (lag-1 noise-type identification, not used for
the intervals).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from benchctl.analysis._lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(__name__, {
    "AdevMinimum": ".limits",
    "AllanResult": ".deviation",
    "adev_minimum": ".limits",
    "avar_limits": ".limits",
    "allan": ".deviation",
    "oadev_from_phase": ".core",
    "phase_from_samples": ".core",
    "tau_grid": ".core",
    "avar_ci": ".edf",
    "edf_exact": ".edf",
    "edf_greenhall": ".edf",
    "identify_alpha": ".noise_id",
})

if TYPE_CHECKING:  # static checkers and IDEs see the eager imports
    from benchctl.analysis.allan.core import oadev_from_phase, phase_from_samples, tau_grid
    from benchctl.analysis.allan.deviation import AllanResult, allan
    from benchctl.analysis.allan.edf import avar_ci, edf_exact, edf_greenhall
    from benchctl.analysis.allan.limits import AdevMinimum, adev_minimum, avar_limits
    from benchctl.analysis.allan.noise_id import identify_alpha

__all__ = [
    "AdevMinimum",
    "AllanResult",
    "adev_minimum",
    "allan",
    "avar_ci",
    "avar_limits",
    "edf_exact",
    "edf_greenhall",
    "identify_alpha",
    "oadev_from_phase",
    "phase_from_samples",
    "tau_grid",
]
