"""benchctl.analysis.allan

Overlapping Allan deviation: τ grids, the OADEV kernel, EDF, noise identification, CIs.

Modules: deviation (``allan``, the entry point), core (τ grid, phase, AVAR from the phase), kernel
(the compiled sum of squared second differences), edf (EDF and intervals), noise_id
(lag-1 noise-type identification).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from benchctl.analysis._lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(__name__, {
    "AllanResult": ".deviation",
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
    from benchctl.analysis.allan.noise_id import identify_alpha

__all__ = [
    "AllanResult",
    "allan",
    "avar_ci",
    "edf_exact",
    "edf_greenhall",
    "identify_alpha",
    "oadev_from_phase",
    "phase_from_samples",
    "tau_grid",
]
