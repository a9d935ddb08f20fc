"""benchctl.analysis.fit

Noise-term fits to an Allan variance: the IEEE Std 952 model and the bench polynomial.

Modules: ieee952 (the fits), model (terms, units, basis, result types), likelihood (the chi-square
likelihood, support statistics, elimination, adequacy).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from benchctl.analysis._lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(__name__, {
    "BenchPolyFit": ".ieee952",
    "fit_bench_poly": ".ieee952",
    "fit_ieee952": ".ieee952",
    "Ieee952Fit": ".model",
    "NoiseTerm": ".model",
    "TERMS": ".model",
    "UNITS": ".model",
})

if TYPE_CHECKING:  # static checkers and IDEs see the eager imports
    from benchctl.analysis.fit.ieee952 import BenchPolyFit, fit_bench_poly, fit_ieee952
    from benchctl.analysis.fit.model import TERMS, UNITS, Ieee952Fit, NoiseTerm

__all__ = [
    "TERMS",
    "UNITS",
    "BenchPolyFit",
    "Ieee952Fit",
    "NoiseTerm",
    "fit_bench_poly",
    "fit_ieee952",
]
