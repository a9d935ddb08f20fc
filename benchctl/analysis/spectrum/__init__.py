"""benchctl.analysis.spectrum

Power spectral density (Welch) and the noise density (g²/Hz, µg/√Hz).

Modules: welch (the PSD accumulated block by block, the noise density).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from benchctl.analysis._lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(__name__, {
    "Psd": ".welch",
    "noise_density_ug_rthz": ".welch",
    "welch_psd": ".welch",
})

if TYPE_CHECKING:  # static checkers and IDEs see the eager imports
    from benchctl.analysis.spectrum.welch import Psd, noise_density_ug_rthz, welch_psd

__all__ = [
    "Psd",
    "noise_density_ug_rthz",
    "welch_psd",
]
