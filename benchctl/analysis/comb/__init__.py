"""benchctl.analysis.comb

Spectral lines and combs: line finding, the comb detector and where a comb must sit.

Modules: lines (lines above a robust floor), psd (the PSD a comb search needs), detect (the
detector), search (trial spacings), null (its null model), expect (where a
read-synchronous comb must sit).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from benchctl.analysis._lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(__name__, {
    "Comb": ".lines",
    "Lines": ".lines",
    "comb_spacing": ".lines",
    "find_lines": ".lines",
    "detect_comb": ".detect",
    "psd_peak_interval": ".detect",
    "comb_nperseg": ".psd",
    "comb_psd": ".psd",
    "check_comb": ".expect",
    "expected_comb_spacing_hz": ".expect",
    "run_comb_check": ".expect",
})

if TYPE_CHECKING:  # static checkers and IDEs see the eager imports
    from benchctl.analysis.comb.detect import detect_comb, psd_peak_interval
    from benchctl.analysis.comb.expect import check_comb, expected_comb_spacing_hz, run_comb_check
    from benchctl.analysis.comb.lines import Comb, Lines, comb_spacing, find_lines
    from benchctl.analysis.comb.psd import comb_nperseg, comb_psd

__all__ = [
    "Comb",
    "Lines",
    "check_comb",
    "comb_nperseg",
    "comb_psd",
    "comb_spacing",
    "detect_comb",
    "expected_comb_spacing_hz",
    "find_lines",
    "psd_peak_interval",
    "run_comb_check",
]
