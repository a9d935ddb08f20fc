"""Noise-term fits to an Allan variance: IEEE Std 952 model and the bench's polynomial model.

IEEE Std 952 (accelerometer form, samples in g, τ in s):

    σ²(τ) = 3Q²/τ² + N²/τ + (2 ln 2/π)·B² + K²τ/3 + R²τ²/2

=====  ==========================  ==========  =======================================
term   name                        unit        relation
=====  ==========================  ==========  =======================================
Q      quantization noise          g·s         σ = √3·Q/τ
N      velocity random walk        g/√Hz       σ(1 s) = N; = one-sided white ASD / √2
B      bias instability            g           floor σ = 0.664·B
K      acceleration random walk    g/√s        σ(3 s) = K  (g·s⁻¹/√Hz)
R      rate ramp (drift)           g/s         σ(√2 s) = R
=====  ==========================  ==========  =======================================

Fit: non-negative least squares (``scipy.optimize.nnls``) for the squared coefficients
(Q², N², B², K², R²) on AVAR, each row weighted by 1/σ_AVAR with σ_AVAR = model·√(2/EDF)
(iteratively reweighted, 4 passes, starting from the measured AVAR). Intervals (1σ) come from the
weighted covariance of the unconstrained linear model, inflated by the number of τ points per
octave (overlapping AVAR at nearby τ are strongly correlated) and by χ²/dof when it exceeds 1.
A term whose squared coefficient is not ≥ 2 standard errors above zero is *not supported by
the data* and is reported as an upper bound only: the smaller of √(c² + 2 s) and the envelope
bound min_τ √(AVAR_hi(τ)/g(τ)) (the term alone would exceed the upper confidence limit).

Bench model: σ(τ) = Σ_{i=1..5} a_i τ^(i-3) by ordinary (unweighted) least squares on ADEV,
a1 [g·s²], a2 [g·s], a3 [g], a4 [g/s], a5 [g/s²], as the bench publishes them.

τ range: when reads oversample updates (repeats > 1) the held samples are correlated over an
update period and bias short τ; the pipeline excludes τ < ``min_updates`` (default 4) update
periods from both fits.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import nnls

from benchctl.analysis._base import Result
from benchctl.analysis.allan import AllanResult

TERMS: tuple[str, ...] = ("Q", "N", "B", "K", "R")
UNITS: dict[str, str] = {"Q": "g·s", "N": "g/√Hz", "B": "g", "K": "g/√s", "R": "g/s"}
_FLICKER = 2.0 * math.log(2.0) / math.pi


def _basis(name: str, tau: np.ndarray) -> np.ndarray:
    return {
        "Q": 3.0 / tau**2,
        "N": 1.0 / tau,
        "B": np.full_like(tau, _FLICKER),
        "K": tau / 3.0,
        "R": tau**2 / 2.0,
    }[name]


@dataclass(frozen=True)
class NoiseTerm(Result):
    """One IEEE 952 coefficient in ``unit``: ``value`` (None when only bounded), 1σ interval
    ``low``…``high``, or ``upper_bound`` when the data cannot support the term."""

    name: str
    unit: str
    supported: bool
    value: float | None
    low: float | None
    high: float | None
    upper_bound: float | None


@dataclass(frozen=True)
class Ieee952Fit(Result):
    """IEEE Std 952 fit: ``terms`` by name; ``tau_min_s``/``tau_max_s`` range used;
    ``white_density_one_sided_ug_rthz`` = √2·N in µg/√Hz (comparable to the PSD's ASD)."""

    terms: dict[str, NoiseTerm]
    tau_min_s: float
    tau_max_s: float
    n_points: int
    chi2_per_dof: float
    white_density_one_sided_ug_rthz: float | None

    def model_avar_g2(self, tau_s: np.ndarray) -> np.ndarray:
        """Fitted AVAR (g²) at ``tau_s`` (supported terms only)."""
        tau = np.asarray(tau_s, dtype=float)
        out = np.zeros_like(tau)
        for name, t in self.terms.items():
            if t.supported and t.value is not None:
                out += t.value**2 * _basis(name, tau)
        return out


def _select(allan: AllanResult, tau_min_s: float | None, tau_max_s: float | None) -> np.ndarray:
    sel = np.isfinite(allan.avar_g2) & (allan.avar_g2 > 0)
    if tau_min_s is not None:
        sel &= allan.tau_s >= tau_min_s * (1 - 1e-12)
    if tau_max_s is not None:
        sel &= allan.tau_s <= tau_max_s * (1 + 1e-12)
    return sel


def fit_ieee952(
    allan: AllanResult,
    *,
    terms: Sequence[str] = TERMS,
    tau_min_s: float | None = None,
    tau_max_s: float | None = None,
    iterations: int = 4,
) -> Ieee952Fit:
    """Weighted NNLS fit of the IEEE 952 model to ``allan`` (see module docstring)."""
    unknown = [t for t in terms if t not in TERMS]
    if unknown:
        raise ValueError(f"unknown noise terms {unknown} (allowed: {', '.join(TERMS)})")
    sel = _select(allan, tau_min_s, tau_max_s)
    tau = allan.tau_s[sel]
    y = allan.avar_g2[sel]
    edf = allan.edf[sel]
    names = [t for t in TERMS if t in terms]
    if tau.size < 2 or not names:
        raise ValueError("not enough Allan points in the fit range")
    G = np.column_stack([_basis(t, tau) for t in names])
    rel = np.sqrt(2.0 / edf)
    model = y.copy()
    coef = np.zeros(len(names))
    for _ in range(iterations):
        sigma = np.maximum(model, 1e-300) * rel
        A = G / sigma[:, None]
        coef, _ = nnls(A, y / sigma)
        new_model = G @ coef
        model = np.where(new_model > 0, new_model, y)
    sigma = np.maximum(model, 1e-300) * rel
    A = G / sigma[:, None]
    cov = np.linalg.pinv(A.T @ A)
    resid = (y - G @ coef) / sigma
    dof = max(1, tau.size - int(np.count_nonzero(coef)))
    chi2_dof = float((resid**2).sum() / dof)
    # AVAR estimates at τ closer than an octave are strongly correlated: count one independent
    # point per octave, and never claim a better fit than the scatter shows
    octaves = math.log2(float(tau.max() / tau.min())) + 1.0
    cov = cov * max(1.0, tau.size / octaves) * max(1.0, chi2_dof)
    hi_avar = allan.ci_high_g[sel] ** 2
    out: dict[str, NoiseTerm] = {}
    for j, name in enumerate(names):
        c2 = float(coef[j])
        s = math.sqrt(max(float(cov[j, j]), 0.0))
        envelope = float(np.sqrt(np.min(hi_avar / _basis(name, tau))))
        if c2 > 0 and c2 >= 2.0 * s:
            out[name] = NoiseTerm(
                name=name, unit=UNITS[name], supported=True, value=math.sqrt(c2),
                low=math.sqrt(max(c2 - s, 0.0)), high=math.sqrt(c2 + s), upper_bound=None,
            )
        else:
            ub = min(math.sqrt(max(c2 + 2.0 * s, 0.0)), envelope)
            out[name] = NoiseTerm(
                name=name, unit=UNITS[name], supported=False, value=None, low=None, high=None,
                upper_bound=ub,
            )
    n_term = out.get("N")
    white = n_term.value * math.sqrt(2.0) * 1e6 if n_term and n_term.value else None
    return Ieee952Fit(
        terms=out,
        tau_min_s=float(tau.min()),
        tau_max_s=float(tau.max()),
        n_points=int(tau.size),
        chi2_per_dof=chi2_dof,
        white_density_one_sided_ug_rthz=white,
    )


@dataclass(frozen=True)
class BenchPolyFit(Result):
    """σ(τ) = a1 τ⁻² + a2 τ⁻¹ + a3 + a4 τ + a5 τ² (OLS on ADEV). Units: a1 g·s², a2 g·s,
    a3 g, a4 g/s, a5 g/s²; ``rms_residual_g`` of the ADEV fit."""

    a1_g_s2: float
    a2_g_s: float
    a3_g: float
    a4_g_per_s: float
    a5_g_per_s2: float
    rms_residual_g: float
    tau_min_s: float
    tau_max_s: float
    n_points: int

    def model_adev_g(self, tau_s: np.ndarray) -> np.ndarray:
        """Fitted ADEV (g) at ``tau_s``."""
        t = np.asarray(tau_s, dtype=float)
        a = (self.a1_g_s2, self.a2_g_s, self.a3_g, self.a4_g_per_s, self.a5_g_per_s2)
        return sum(a[i] * t ** (i - 2) for i in range(5))


def fit_bench_poly(
    allan: AllanResult, *, tau_min_s: float | None = None, tau_max_s: float | None = None
) -> BenchPolyFit:
    """The bench's own model σ(τ) = Σ_{i=1..5} a_i τ^(i-3) by ordinary least squares."""
    sel = _select(allan, tau_min_s, tau_max_s)
    tau = allan.tau_s[sel]
    y = allan.adev_g[sel]
    if tau.size < 5:
        raise ValueError("the bench model needs at least 5 Allan points in the fit range")
    X = np.column_stack([tau ** (i - 3) for i in range(1, 6)])
    a, *_ = np.linalg.lstsq(X, y, rcond=None)
    rms = float(np.sqrt(np.mean((y - X @ a) ** 2)))
    return BenchPolyFit(
        a1_g_s2=float(a[0]), a2_g_s=float(a[1]), a3_g=float(a[2]), a4_g_per_s=float(a[3]),
        a5_g_per_s2=float(a[4]), rms_residual_g=rms, tau_min_s=float(tau.min()),
        tau_max_s=float(tau.max()), n_points=int(tau.size),
    )
