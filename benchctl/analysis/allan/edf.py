"""EDF and confidence intervals of the overlapping Allan variance: Greenhall's general EDF
algorithm (Greenhall & Riley 2003; NIST SP 1065 §5.2.4), the exact second-order statistics
of the AVAR for sampled power-law noise (covariance between τ, exact EDF) and the intervals
(a three-moment shifted chi-square); see :mod:`benchctl.analysis.allan.deviation`.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Literal

import numpy as np
from scipy.special import chdtri

from benchctl.analysis.allan.greenhall import edf_greenhall

TauGridKind = Literal["octave", "decade", "dense"]


def edf_oavar(alpha: int, n_phase: int, m: int) -> float:
    """EDF of the overlapping AVAR used for the confidence intervals (``n_phase`` = N + 1
    phase points): :func:`edf_exact` (Greenhall's eq. 10 summed exactly for the sampled
    process; his algorithm :func:`edf_greenhall` for flicker PM). Clipped to ≥ 1."""
    return edf_exact(int(alpha), int(n_phase) - 1, int(m))


# ---------------------------------------------------------------------------------------------
# Exact second-order statistics of the overlapping AVAR for sampled power-law noise.
#
# z_i(m) = x_{i+2m} - 2x_{i+m} + x_i; for Gaussian noise Cov(Σz_i(m1)², Σz_j(m2)²) =
# 2 Σ_k n(k) D(k)², D(k) = Σ_ab c_a c_b R(k + a·m1 - b·m2), c = (1, -2, 1), R the generalised
# autocovariance of the phase (sample units, unit coefficient), n(k) the number of index pairs
# at lag k. This is Greenhall's eq. (10) written for the sampled process and summed without
# truncation (short lag segments exactly, long ones by Gauss-Legendre quadrature).

KERNELS: tuple[str, ...] = ("Q", "N", "B", "K")  # white PM, white FM, flicker FM, RW FM
_KERNEL_OF_ALPHA: dict[int, str] = {2: "Q", 0: "N", -1: "B", -2: "K"}
_C = (1.0, -2.0, 1.0)
_SHORT = 64
_GL_X, _GL_W = np.polynomial.legendre.leggauss(24)


def _gacov(kernel: str, t: np.ndarray) -> np.ndarray:
    """Generalised autocovariance of the phase for unit IEEE coefficient, τ0 = 1.

    N: x = cumsum of white y → -|t|/2; B: flicker FM → t² ln|t| / (2π);
    K: y = cumsum of white (discrete random walk) → (|t|³ - |t|)/12; Q: white phase → δ(t).
    Normalised so that the AVAR at factor m is 1/m, 2 ln2/π, m/3 (+1/(6m)), 3/m²."""
    a = np.abs(t)
    if kernel == "N":
        return -0.5 * a
    if kernel == "K":
        return (a**3 - a) / 12.0
    if kernel == "B":
        safe = np.where(a > 0, a, 1.0)
        return np.where(a > 0, t * t * np.log(safe), 0.0) / (2.0 * math.pi)
    if kernel == "Q":
        return np.where(a < 0.5, 1.0, 0.0)
    raise ValueError(kernel)


def _inner(kernel: str, u: np.ndarray, h: int) -> np.ndarray:
    """Second difference Σ_a c_a R(u + a·h) of the unit kernel, in closed form away from the
    window (-2h, 0) so that large |u| ≫ h does not cancel catastrophically."""
    out = np.zeros_like(u, dtype=float)
    near = (u > -2 * h - 1) & (u < 1)
    un = u[near]
    for a in range(3):
        out[near] += _C[a] * _gacov(kernel, un + a * h)
    far = ~near
    uf = u[far]
    hf = float(h)
    if kernel == "K":  # Δ²(u³ - u)/12 = ±(h²u + h³)/2 outside the window
        out[far] = np.where(uf > 0, 1.0, -1.0) * (hf * hf * uf + hf**3) / 2.0
    elif kernel == "B":  # Δ²[u² ln|u|] = 2h² ln|u| + Σ_a c_a (u + a h)² log1p(a h/u)
        acc = 2.0 * hf * hf * np.log(np.abs(uf))
        for a in (1, 2):
            acc += _C[a] * (uf + a * hf) ** 2 * np.log1p(a * hf / uf)
        out[far] = acc / (2.0 * math.pi)
    return out  # N: Δ²|u| = 0 and Q: δ = 0 outside the window


def d_lag(kernel: str, k: np.ndarray, m1: int, m2: int) -> np.ndarray:
    """Cov(z_i(m1), z_j(m2)) at lag k = i - j for unit coefficient (sample units), m1 ≤ m2.

    Inner difference (step m1) in closed form far from its window (:func:`_inner`), outer
    difference (step m2) direct; flicker far from the core (|k| > 20(m1 + m2)) uses the
    asymptote m1²m2² times the fourth derivative of R, -m1²m2²/(πk²)."""
    far = np.zeros(k.shape, dtype=bool)
    if kernel == "B":
        far = np.abs(k) > 20.0 * (m1 + m2)
    kn = np.where(far, 0.0, k)
    out = np.zeros_like(k, dtype=float)
    for b in range(3):
        out += _C[b] * _inner(kernel, kn - b * m2, m1)
    if kernel == "B":
        kf = np.where(far, k, 1.0)
        out = np.where(far, -((float(m1) * m2) ** 2) / (math.pi * kf * kf), out)
    return out


def _lag_nodes(lo: int, hi: int, knots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights approximating Σ_{k=lo}^{hi} f(k) for f piecewise smooth between the
    integer ``knots``: segments ≤ 64 lags summed exactly, longer ones by 24-point Gauss-Legendre
    over their midpoint cells; every knot is its own exact node."""
    cuts = np.unique(np.clip(np.concatenate([knots, knots + 1, [lo, hi + 1]]), lo, hi + 1))
    nodes: list[np.ndarray] = []
    weights: list[np.ndarray] = []
    for s, e in itertools.pairwise(cuts):
        if e - s <= _SHORT:
            nodes.append(np.arange(s, e, dtype=float))
            weights.append(np.ones(int(e - s)))
        else:
            a, b = s - 0.5, e - 0.5
            nodes.append(0.5 * (b - a) * _GL_X + 0.5 * (a + b))
            weights.append(0.5 * (b - a) * _GL_W)
    return np.concatenate(nodes), np.concatenate(weights)


def _pair_nodes(m1: int, m2: int, n1: int, n2: int, tails: bool) -> tuple[np.ndarray, np.ndarray]:
    """Lag nodes/weights (times the pair count n(k)) for the τ pair (m1, m2), terms n1, n2."""
    lo, hi = -(n2 - 1), n1 - 1
    core = np.array([b * m2 - a * m1 for a in range(3) for b in range(3)], dtype=np.int64)
    knots = np.concatenate([core, [0, n1 - n2]])
    c_lo, c_hi = int(core.min()), int(core.max())
    if tails:  # flicker: D decays as 1/k² outside the core; geometric knots out to the ends
        span = max(c_hi - c_lo, 1)
        n_geo = max(1, math.ceil(math.log2(max(n1, n2) / span)) + 2)
        geo = (span * 2 ** np.arange(n_geo)).astype(np.int64)
        knots = np.concatenate([knots, c_lo - geo, c_hi + geo])
    else:
        lo, hi = max(lo, c_lo), min(hi, c_hi)
    k, w = _lag_nodes(lo, hi, knots[(knots >= lo) & (knots <= hi + 1)])
    cnt = np.minimum(n1, n2 + k) - np.maximum(0, k)
    return k, w * np.maximum(cnt, 0)


@lru_cache(maxsize=64)
def avar_cov_basis(ms: tuple[int, ...], n_samples: int) -> np.ndarray:
    """T[p, q, i, j] (kernels p, q in :data:`KERNELS`) in sample units (τ0 = 1):
    Cov(AVAR_i, AVAR_j) = Σ_pq c_p c_q T[p, q, i, j] for unit-τ0 coefficients c (see
    :func:`avar_covariance`)."""
    nk = len(KERNELS)
    t = len(ms)
    out = np.zeros((nk, nk, t, t))
    terms = [n_samples + 1 - 2 * m for m in ms]
    for i in range(t):
        for j in range(i, t):
            m1, m2, n1, n2 = ms[i], ms[j], terms[i], terms[j]
            if n1 < 1 or n2 < 1:
                continue
            norm = 2.0 / (n1 * n2 * 4.0 * m1 * m1 * m2 * m2)
            k, w = _pair_nodes(m1, m2, n1, n2, tails=True)
            d = np.array([d_lag(p, k, m1, m2) for p in KERNELS])
            gram = (d * w) @ d.T * norm
            out[:, :, i, j] = gram
            out[:, :, j, i] = gram
    return out


_KERNEL_TAU_EXP = {"Q": -2, "N": -1, "B": 0, "K": 1}


def avar_covariance(
    coef: dict[str, float], ms: np.ndarray, n_samples: int, fs_hz: float
) -> np.ndarray:
    """Covariance matrix (g⁴) of the overlapping AVAR estimates at factors ``ms`` for Gaussian
    noise with IEEE 952 squared coefficients ``coef`` (Q² g²s², N² g²/Hz, B² g², K² g²/s; other
    names ignored: a rate ramp is deterministic and adds no variance)."""
    tau0 = 1.0 / fs_hz
    c = np.array([coef.get(p, 0.0) * tau0 ** _KERNEL_TAU_EXP[p] for p in KERNELS])
    basis = avar_cov_basis(tuple(int(m) for m in ms), int(n_samples))
    return np.einsum("p,q,pqij->ij", c, c, basis)


SKEW_NODES = 256
"""Nodes of the Nyström discretisation of the z covariance used for the skewness."""
Q_SHAPE_SHARE = 0.01
"""Largest share of the AVAR the δ kernel Q may carry for the Nyström skewness (which
cannot represent it) to be used without it."""


@dataclass(frozen=True)
class KernelMoments:
    """Moments of AVAR(m) (sample units, τ0 = 1) for a mixture c of the unit kernels
    :data:`KERNELS`: E[AVAR] = c·``mean``, Var[AVAR] = cᵀ ``var`` c (exact sums); third
    order from the Nyström matrices C_p of the z covariance: tr C³ = Σ c_p c_q c_r
    ``tr3[p,q,r]``, tr C² = cᵀ ``tr2`` c, over the kernels ``shaped`` (None: the nodes do not
    resolve the kernels here)."""

    mean: np.ndarray
    var: np.ndarray
    tr2: np.ndarray | None
    tr3: np.ndarray | None
    shaped: tuple[int, ...]


@lru_cache(maxsize=4096)
def kernel_moments(n_samples: int, m: int) -> KernelMoments:
    """:class:`KernelMoments` at averaging factor ``m`` for ``n_samples`` samples.

    Mean and variance exact (the sums of :func:`avar_cov_basis` at one τ). The skewness
    uses the Toeplitz covariance C of the z_i itself when it has ≤ :data:`SKEW_NODES` rows,
    else its :data:`SKEW_NODES`-point Nyström discretisation where the node spacing is ≤ m/4
    (≤ 1.6 % error in the skewness against the full matrix, tests/test_analysis_allan.py;
    there the EDF is ≤ ≈ 100 and the shape matters); the δ kernel Q takes part only in the
    exact case."""
    n_terms = n_samples + 1 - 2 * m
    k, w = _pair_nodes(m, m, n_terms, n_terms, tails=True)
    d = np.array([d_lag(p, k, m, m) for p in KERNELS])
    norm = 1.0 / (2.0 * m * m * n_terms)
    var = 2.0 * ((d * w) @ d.T) * norm**2
    mean = np.array([float(d_lag(p, np.zeros(1), m, m)[0]) for p in KERNELS]) / (2.0 * m * m)
    p = min(n_terms, SKEW_NODES)
    h = n_terms / p
    if h > m / 4.0:
        return KernelMoments(mean, var, None, None, ())
    shaped = tuple(range(len(KERNELS))) if p == n_terms else (1, 2, 3)
    lags = h * np.arange(-(p - 1), p, dtype=float)
    idx = np.arange(p)
    ij = (idx[:, None] - idx[None, :]) + p - 1
    mats = [(d_lag(KERNELS[q], lags, m, m) * h)[ij] for q in shaped]
    ns = len(shaped)
    tr2 = np.array([[float(np.sum(a * b)) for b in mats] for a in mats])
    tr3 = np.zeros((ns, ns, ns))
    for i, j in itertools.combinations_with_replacement(range(ns), 2):
        prod = mats[i] @ mats[j]
        for r in range(ns):
            v = float(np.sum(prod * mats[r]))
            for perm in itertools.permutations((i, j, r)):
                tr3[perm] = v  # symmetric matrices: every order has the same trace
    return KernelMoments(mean, var, tr2, tr3, shaped)


def mixture_moments(c: np.ndarray, n_samples: int, m: int) -> tuple[float, float, float | None]:
    """(E[AVAR], Var[AVAR], standardised skewness or None) at factor ``m`` for the mixture
    ``c`` of the unit kernels :data:`KERNELS` (sample units). Skewness None where
    :func:`kernel_moments` has no shape, or where only the Nyström exists and Q carries more
    than :data:`Q_SHAPE_SHARE` of the AVAR (a smaller share is left out of the shape)."""
    km = kernel_moments(int(n_samples), int(m))
    mean = float(c @ km.mean)
    var = float(c @ km.var @ c)
    if km.tr2 is None or km.tr3 is None:
        return mean, var, None
    if len(km.shaped) < len(KERNELS) and c[0] * km.mean[0] > Q_SHAPE_SHARE * mean:
        return mean, var, None
    cs = c[list(km.shaped)]
    tr2 = float(cs @ km.tr2 @ cs)
    if tr2 <= 0:
        return mean, var, None
    tr3 = float(np.einsum("p,q,r,pqr->", cs, cs, cs, km.tr3))
    return mean, var, 8.0 * tr3 / (2.0 * tr2) ** 1.5


def estimator_quantiles(
    edf: np.ndarray, skew: np.ndarray, p_lo: float, p_hi: float
) -> tuple[np.ndarray, np.ndarray]:
    """Quantiles ``p_lo`` and ``p_hi`` of AVAR_estimate / AVAR_true for estimators with EDF
    ``edf`` and standardised skewness ``skew`` (arrays over τ): a shifted chi-square
    a + b·χ²_ν' matching mean 1, variance 2/EDF and the skewness (Pearson 1959; ν' =
    8/skew²); plain χ²_EDF/EDF where ν' > 1e4 or the shifted ``p_lo`` quantile would not be
    positive (then both quantiles are plain)."""
    edf = np.asarray(edf, dtype=float)
    skew = np.asarray(skew, dtype=float)
    ok = np.isfinite(skew) & (skew > 0)
    nu = np.where(ok, 8.0 / np.where(ok, skew, 1.0) ** 2, 1.0)
    b = np.sqrt(2.0 / edf) / np.sqrt(2.0 * nu)
    a = 1.0 - b * nu
    s_lo = a + b * chdtri(nu, 1.0 - p_lo)  # chdtri(ν, 1 - p) is the χ²_ν quantile p
    use = ok & (nu < 1e4) & (s_lo > 0)
    q_lo = np.where(use, s_lo, chdtri(edf, 1.0 - p_lo) / edf)
    q_hi = np.where(use, a + b * chdtri(nu, 1.0 - p_hi), chdtri(edf, 1.0 - p_hi) / edf)
    return q_lo, q_hi


def nu_eff(edf: np.ndarray, floor: float) -> np.ndarray:
    """EDF with a relative systematic AVAR error ``floor`` added in quadrature:
    ν_eff = 1/(1/ν + f²/2)."""
    return 1.0 / (1.0 / np.asarray(edf, dtype=float) + floor * floor / 2.0)


def chi2_skew(edf: np.ndarray | float) -> np.ndarray:
    """Skewness √(8/EDF) of χ²_EDF/EDF (the shape used when no other is known)."""
    return np.sqrt(8.0 / np.asarray(edf, dtype=float))


def edf_exact(alpha: int, n_samples: int, m: int) -> float:
    """EDF 2 E[AVAR]²/Var[AVAR] of the overlapping AVAR for sampled power-law noise ``alpha``
    ∈ {2, 0, -1, -2} (exact sum; flicker PM α = 1 uses :func:`edf_greenhall`). Clipped
    to ≥ 1."""
    if alpha == 1 or alpha not in _KERNEL_OF_ALPHA:
        return edf_greenhall(int(alpha), n_samples + 1, m)
    mean, var, _ = mixture_moments(_unit(alpha), int(n_samples), int(m))
    return max(1.0, 2.0 * mean * mean / var)


def _unit(alpha: int) -> np.ndarray:
    c = np.zeros(len(KERNELS))
    c[KERNELS.index(_KERNEL_OF_ALPHA[alpha])] = 1.0
    return c


def avar_ci(
    avar: float, alpha: int, n_samples: int, m: int, confidence: float
) -> tuple[float, float, float]:
    """(EDF, low, high) two-sided AVAR bounds (g²) at ``confidence`` for one estimate of pure
    power-law noise ``alpha`` (:func:`estimator_quantiles` with the kernel's skewness; plain
    chi-square for flicker PM and where no skewness is known). Mixtures:
    :mod:`benchctl.analysis.allan.mixture`."""
    edf = edf_exact(alpha, n_samples, m)
    skew = None
    if alpha in _KERNEL_OF_ALPHA:
        skew = mixture_moments(_unit(alpha), int(n_samples), int(m))[2]
    s = np.array([chi2_skew(edf) if skew is None else skew])
    tail = (1.0 - confidence) / 2.0
    q_lo, q_hi = estimator_quantiles(np.array([edf]), s, tail, 1.0 - tail)
    return edf, avar / float(q_hi[0]), avar / float(q_lo[0])
