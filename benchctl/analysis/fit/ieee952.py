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

Fit (:func:`fit_ieee952`): maximum likelihood for the chi-square statistics of the AVAR
estimates — each point AVAR_i ~ μ_i·χ²_ν/ν (gamma likelihood), μ = Σ c_j g_j(τ_i) with the
squared coefficients c_j ≥ 0, by Fisher scoring (IRLS with bounded NNLS steps). ν_i is the EDF
of the point under the *fitted model* (exact second-order statistics of the overlapping AVAR for
the mixture of noises, :func:`benchctl.analysis.allan.deviation.avar_cov_basis`), combined with a
systematic floor f (relative AVAR error, independent between τ): ν_eff = 1/(1/ν + f²/2);
f = 2 % (:data:`SYSTEMATIC_FLOOR`) unless the model is inadequate (below).

*Envelope*: no term alone may exceed the upper limit of any point of the fit range (excluded
ones included) at the simultaneous 99 % level (one-sided 0.99^(1/points), with ν_eff):
c_j ≤ min_i hi_i/g_j(τ_i), a bound of the fit. *Contradiction*: a supported term is dropped
(bounded) when two or more points lie below its 0.1 % quantile and their likelihood-ratio
statistic exceeds χ²₀.₉₉(points) (:func:`_contradiction`).

*Supported*: backward elimination with the likelihood-ratio statistic Λ_j = 2(ℓ_full -
ℓ_without j) at the same ν, corrected for the τ-to-τ correlation that the independent-point
likelihood ignores (Rotnitzky–Jewell: Λ* = Λ·var_naive/var_robust, the robust variance a
sandwich with the model's full AVAR covariance; adjacent octaves correlate ≈ 0.5 for white FM,
≈ 0.9 for random-walk FM). A term is supported when Λ* ≥ :data:`SUPPORT_THRESHOLD` (per term,
calibrated by simulation; docs/analysis/fit.md gives the measured false-positive rates). 1σ
intervals of c_j from the sandwich covariance; a dropped term gets the upper bound
√min(c_j + 2σ_j, envelope) of the last fit that held it.

*Adequacy*: χ²/dof = rᵀΣ⁻¹r/(points - terms) with the model's full covariance and the 2 %
floor. Above :data:`GOF_THRESHOLD` the power-law model does not describe the data: a robust
one-sided (biweight) fit marks τ points *above* the model with deviance residual >
:data:`OUTLIER_Z` (lines, combs add power), they are excluded, the floor is raised until
Pearson χ²/dof = 1 on the rest (Paule–Mandel), and ``model_adequate``/``warnings``/
``excluded_tau_s`` say so.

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

from benchctl.analysis._base import Result
from benchctl.analysis.allan.deviation import AllanResult
from benchctl.analysis.fit.likelihood import (
    Contradicted,
    FitProblem,
    adequacy,
    backward_eliminate,
    chi2_per_dof_of,
    make_problem,
)
from benchctl.analysis.fit.model import (
    GOF_THRESHOLD,
    SYSTEMATIC_FLOOR,
    TERMS,
    UNITS,
    Ieee952Fit,
    NoiseTerm,
    select_tau,
)


def fit_ieee952(
    allan: AllanResult,
    *,
    terms: Sequence[str] = TERMS,
    tau_min_s: float | None = None,
    tau_max_s: float | None = None,
) -> Ieee952Fit:
    """Maximum-likelihood fit of the IEEE 952 model to ``allan`` (see module docstring)."""
    unknown = [t for t in terms if t not in TERMS]
    if unknown:
        raise ValueError(f"unknown noise terms {unknown} (allowed: {', '.join(TERMS)})")
    sel = select_tau(allan, tau_min_s, tau_max_s)
    names = [t for t in TERMS if t in terms]
    if int(sel.sum()) < 2 or not names:
        raise ValueError("not enough Allan points in the fit range")
    full = make_problem(allan, sel, names)
    p, keep, floor = adequacy(full)
    p.floor = floor
    theta, lam, sd_final, info, contradicted = backward_eliminate(p, floor)
    n_free = int(np.count_nonzero(theta))
    gof = chi2_per_dof_of(p, theta, SYSTEMATIC_FLOOR, n_free)
    upper = p.upper()
    out = {name: _term(j, name, theta, sd_final, lam, info, upper, p.scale)
           for j, name in enumerate(names)}
    n_term = out.get("N")
    white = n_term.value * math.sqrt(2.0) * 1e6 if n_term and n_term.value else None
    excluded = full.tau[~keep]
    adequate = gof <= GOF_THRESHOLD and excluded.size == 0
    return Ieee952Fit(
        terms=out,
        tau_min_s=float(full.tau.min()),
        tau_max_s=float(full.tau.max()),
        n_points=int(p.tau.size),
        chi2_per_dof=gof,
        dof=max(1, int(p.tau.size) - n_free),
        white_density_one_sided_ug_rthz=white,
        model_adequate=adequate,
        systematic_floor=floor,
        excluded_tau_s=excluded,
        warnings=_warnings(full, p, theta, keep, gof, floor)
        + _contradiction_warnings(names, contradicted, theta, p.scale),
    )


def _contradiction_warnings(names: list[str], contradicted: Contradicted, theta: np.ndarray,
                            scale: np.ndarray) -> tuple[str, ...]:
    """One sentence per term the data contradicted (the term alone lies far above two or more
    points): it was bounded, or, the last term left, kept at its largest uncontradicted
    value."""
    out = []
    for j, (th, tau, kept) in sorted(contradicted.items()):
        name = names[j]
        pts = ", ".join(f"{t:g} s" for t in tau)
        first = (f"{name} = {math.sqrt(max(th, 0.0) * float(scale[j])):.3g} {UNITS[name]} "
                 f"alone lies far above the data at tau = {pts}")
        if kept:
            kept_at = math.sqrt(max(float(theta[j]), 0.0) * float(scale[j]))
            out.append(f"{first}: it is the only term left and was kept at {name} = "
                       f"{kept_at:.3g} {UNITS[name]}, the largest value those points allow")
        else:
            out.append(f"{first}: it is reported as a bound, not supported")
    return tuple(out)


def _term(j: int, name: str, theta: np.ndarray, sd: np.ndarray, lam: np.ndarray,
          dropped: dict[int, tuple[float, float, float]], upper: np.ndarray,
          scale: np.ndarray) -> NoiseTerm:
    """NoiseTerm of coefficient ``j``: value with 1σ interval, or (dropped) the upper bound
    θ + 2σ of the fit that still held it, capped by the envelope."""
    s = float(scale[j])
    if j in dropped:
        th, sdj, lr = dropped[j]
        ub = min(max(th, 0.0) + 2.0 * sdj, float(upper[j]))
        return NoiseTerm(name=name, unit=UNITS[name], supported=False, value=None, low=None,
                         high=None, upper_bound=math.sqrt(max(ub, 0.0) * s), lr_statistic=lr)
    c, sdj = float(theta[j]) * s, float(sd[j]) * s
    return NoiseTerm(name=name, unit=UNITS[name], supported=True, value=math.sqrt(c),
                     low=math.sqrt(max(c - sdj, 0.0)), high=math.sqrt(c + sdj),
                     upper_bound=None, lr_statistic=float(lam[j]))


def _warnings(full: FitProblem, p: FitProblem, theta: np.ndarray, keep: np.ndarray, gof: float,
              floor: float) -> tuple[str, ...]:
    """Report text when the power-law model does not describe the data."""
    out: list[str] = []
    if gof > GOF_THRESHOLD:
        out.append(
            f"power-law model does not describe the data: chi2/dof = {gof:.1f} with the "
            f"statistical errors (threshold {GOF_THRESHOLD:g}); a systematic error of "
            f"{100 * floor:.0f} % in AVAR was added to the fit"
        )
    if not keep.all():
        ratio = full.d[~keep] / np.maximum(full.g[~keep] @ theta, 1e-300)
        pts = ", ".join(f"{t:g} s (data/model ADEV {math.sqrt(r):.2f})"
                        for t, r in zip(full.tau[~keep], ratio, strict=True))
        out.append(
            "tau points not described by the power-law model (spectral lines, combs or "
            f"other non-power-law content) were left out of the fit: {pts}"
        )
    return tuple(out)

@dataclass(frozen=True)
class BenchPolyFit(Result):
    """σ(τ) = a1 τ⁻² + a2 τ⁻¹ + a3 + a4 τ + a5 τ² (OLS on ADEV). Units: a1 g·s², a2 g·s,
    a3 g, a4 g/s, a5 g/s²; ``rms_residual_g`` of the ADEV fit; ``warnings`` human-readable
    caveats of the fit (one sentence each) for the report: every negative coefficient, and
    τ where the fitted ADEV is not positive."""

    a1_g_s2: float
    a2_g_s: float
    a3_g: float
    a4_g_per_s: float
    a5_g_per_s2: float
    rms_residual_g: float
    tau_min_s: float
    tau_max_s: float
    n_points: int
    warnings: tuple[str, ...] = ()

    def model_adev_g(self, tau_s: np.ndarray) -> np.ndarray:
        """Fitted ADEV (g) at ``tau_s``."""
        t = np.asarray(tau_s, dtype=float)
        a = (self.a1_g_s2, self.a2_g_s, self.a3_g, self.a4_g_per_s, self.a5_g_per_s2)
        return sum(a[i] * t ** (i - 2) for i in range(5))


def fit_bench_poly(
    allan: AllanResult, *, tau_min_s: float | None = None, tau_max_s: float | None = None
) -> BenchPolyFit:
    """The bench's own model σ(τ) = Σ_{i=1..5} a_i τ^(i-3) by ordinary least squares."""
    sel = select_tau(allan, tau_min_s, tau_max_s)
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
        warnings=_bench_warnings(a, tau, X @ a),
    )


_BENCH_UNITS = ("g·s²", "g·s", "g", "g/s", "g/s²")


def _bench_warnings(a: np.ndarray, tau: np.ndarray, model: np.ndarray) -> tuple[str, ...]:
    """One sentence naming every negative coefficient (a noise term cannot be negative: the
    polynomial then only follows the curve, its coefficients are not noise levels) and one
    when the fitted ADEV itself is not positive at some τ of the fit range."""
    neg = [f"a{i + 1} = {v:.3g} {_BENCH_UNITS[i]}" for i, v in enumerate(a) if v < 0]
    out = []
    if neg:
        out.append(f"bench model coefficient{'s' if len(neg) > 1 else ''} " + ", ".join(neg)
                   + f" {'are' if len(neg) > 1 else 'is'} negative: the polynomial follows "
                   "the ADEV curve but its coefficients are not noise levels")
    bad = tau[model <= 0]
    if bad.size:
        out.append("the bench model's ADEV is not positive at tau = "
                   + ", ".join(f"{t:g} s" for t in bad))
    return tuple(out)
