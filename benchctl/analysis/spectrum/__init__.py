"""benchctl.analysis.spectrum

Power spectral density (Welch) and the noise density (g²/Hz, µg/√Hz).

Modules: welch (the PSD accumulated block by block), edf (equivalent degrees of freedom of a
Welch bin and of a mean over bins), density (the noise density, its interval and caveats).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from benchctl.analysis._lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(__name__, {
    "NoiseDensity": ".density",
    "Psd": ".welch",
    "band_mean_dof": ".edf",
    "noise_density": ".density",
    "noise_density_ug_rthz": ".density",
    "welch_bin_dof": ".edf",
    "welch_psd": ".welch",
})

if TYPE_CHECKING:  # static checkers and IDEs see the eager imports
    from benchctl.analysis.spectrum.density import (
        NoiseDensity,
        noise_density,
        noise_density_ug_rthz,
    )
    from benchctl.analysis.spectrum.edf import band_mean_dof, welch_bin_dof
    from benchctl.analysis.spectrum.welch import Psd, welch_psd

__all__ = [
    "NoiseDensity",
    "Psd",
    "band_mean_dof",
    "noise_density",
    "noise_density_ug_rthz",
    "welch_bin_dof",
    "welch_psd",
]
