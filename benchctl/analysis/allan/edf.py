"""EDF and confidence intervals of the overlapping Allan variance: Greenhall's general EDF
algorithm (Greenhall & Riley 2003; NIST SP 1065 §5.2.4), the exact second-order statistics
of the AVAR for sampled power-law noise (covariance between τ, exact EDF) and the intervals
(a three-moment shifted chi-square); see :mod:`benchctl.analysis.allan.deviation`.
"""

from __future__ import annotations

import itertools
import math
from functools import lru_cache
from typing import Literal

import numpy as np
from scipy.stats import chi2

TauGridKind = Literal["octave", "decade", "dense"]


# ---------------------------------------------------------------------------------------------
# EDF: Greenhall's general algorithm (Greenhall & Riley 2003, "Uncertainty of stability variances
# based on finite differences"; NIST SP 1065 §5.2.4) for the overlapping (unmodified) AVAR, d = 2.

_J_MAX = 100
# Greenhall & Riley 2003 Table 2 (unmodified variance, d = 2): large-r approximation
# 1/EDF = (a0 - a1/r)/r for alpha = 2 … -2
_TABLE2_D2: dict[int, tuple[float, float]] = {
    2: (35.0 / 18.0, 1.0), 1: (790.0, 410.0), 0: (2.0 / 3.0, 1.0 / 3.0),
    -1: (0.852, 0.375), -2: (1.079, 0.368),
}
_TABLE3_D2 = (15.23, 12.0)  # alpha = 1, d = 2: b0 + b1·ln m


def _sw(t: np.ndarray, alpha: int) -> np.ndarray:
    """Generalised autocovariance of the twice-integrated phase (Greenhall eq. 7)."""
    a = np.abs(t)
    with np.errstate(divide="ignore", invalid="ignore"):
        lg = np.where(a > 0, np.log(np.where(a > 0, a, 1.0)), 0.0)
    if alpha == 2:
        return -a
    if alpha == 1:
        return t**2 * lg
    if alpha == 0:
        return a**3
    if alpha == -1:
        return t**4 * lg
    if alpha == -2:
        return a**5
    if alpha == -3:
        return t**6 * lg
    if alpha == -4:
        return a**7
    raise ValueError(f"alpha {alpha} outside -4…2")


def _sx(t: np.ndarray, f: float, alpha: int) -> np.ndarray:
    """Greenhall eq. 8 (``f = inf``: the continuous limit)."""
    if math.isinf(f):
        return _sw(t, alpha + 2)
    return f**2 * (2 * _sw(t, alpha) - _sw(t - 1.0 / f, alpha) - _sw(t + 1.0 / f, alpha))


def _sz(t: np.ndarray, f: float, alpha: int) -> np.ndarray:
    """Greenhall eq. 9 for d = 2 (autocovariance of the second difference at lag t·τ)."""
    return (
        6 * _sx(t, f, alpha) - 4 * _sx(t - 1, f, alpha) - 4 * _sx(t + 1, f, alpha)
        + _sx(t - 2, f, alpha) + _sx(t + 2, f, alpha)
    )


def _basic_sum(j: int, m_terms: float, s: float, f: float, alpha: int) -> float:
    """Greenhall eq. 10 divided by sz(0)²·M: the reciprocal EDF."""
    jj = np.arange(1, j, dtype=float)
    sz0 = float(_sz(np.zeros(1), f, alpha)[0])
    szj = float(_sz(np.array([j / s]), f, alpha)[0])
    total = sz0**2 + (1 - j / m_terms) * szj**2
    total += float(np.sum(2 * (1 - jj / m_terms) * _sz(jj / s, f, alpha) ** 2))
    return total / (sz0**2 * m_terms)


@lru_cache(maxsize=4096)
def edf_greenhall(alpha: int, n_phase: int, m: int) -> float:
    """EDF of the overlapping AVAR (d = 2, F = S = m) by Greenhall's algorithm.

    ``alpha`` power-law exponent of the frequency (acceleration) PSD, 2 … -2; ``n_phase`` phase
    points (samples + 1); ``m`` averaging factor. Cases 2–4 of Greenhall & Riley (2003); the
    one corner it leaves open (white PM with M/m ≤ 2) uses SP 1065 Table 5.
    """
    n = float(n_phase)
    m_terms = n - 2 * m  # M = 1 + floor(S(N - L)/m), L = m/F + m·d = 1 + 2m
    if m_terms < 1:
        return float("nan")
    r = m_terms / m
    j = min(m_terms, 3 * m)
    if alpha <= 0:
        if j <= _J_MAX:
            fp = float(m) if 3 * m <= _J_MAX else math.inf
            inv = _basic_sum(int(j), m_terms, m, fp, alpha)
        elif r > 3:
            a0, a1 = _TABLE2_D2[alpha]
            inv = (a0 - a1 / r) / r
        else:
            inv = _basic_sum(_J_MAX, _J_MAX, _J_MAX / r, math.inf, alpha)
    elif alpha == 1:
        if j <= _J_MAX:
            inv = _basic_sum(int(j), m_terms, m, float(m), 1)
        else:
            b0, b1 = _TABLE3_D2
            if r > 3:
                a0, a1 = _TABLE2_D2[1]
                inv = (a0 - a1 / r) / (r * (b0 + b1 * math.log(m)) ** 2)
            else:
                mp = _J_MAX / r
                inv = _basic_sum(_J_MAX, _J_MAX, mp, mp, 1) * float(
                    _sz(np.zeros(1), mp, 1)[0]
                ) ** 2 / (b0 + b1 * math.log(m)) ** 2
    else:
        if math.ceil(r) <= 2:  # not covered by the paper's closed form: SP 1065 Table 5
            return max(1.0, (n + 1) * (n - 2 * m) / (2 * (n - m)))
        inv = (70.0 / 36.0 - 1.0 / r) / m_terms  # a0 = C(8,4)/C(4,2)², a1 = d/2
    return max(1.0, 1.0 / inv)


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


@lru_cache(maxsize=4096)
def _pure_cumulants(kernel: str, n_samples: int, m: int) -> tuple[float, float, float]:
    """(mean, variance, standardised skewness) of Σ z_i² for pure noise ``kernel`` (unit
    coefficient, sample units). Mean and variance exact (see :func:`avar_cov_basis`); the
    skewness κ3/κ2^1.5 (κ3 = 8 tr C³, C the Toeplitz covariance of z) from C itself when it has
    ≤ 512 rows, else from its 512-point Nyström discretisation (the kernel is smooth on the
    scale m ≫ the node spacing where this matters; not used for the δ kernel Q)."""
    n_terms = n_samples + 1 - 2 * m
    k, w = _pair_nodes(m, m, n_terms, n_terms, tails=kernel == "B")
    d = d_lag(kernel, k, m, m)
    k1 = n_terms * float(d_lag(kernel, np.zeros(1), m, m)[0])
    k2 = 2.0 * float(np.sum(w * d * d))
    p = min(n_terms, 512)
    h = n_terms / p
    if kernel == "Q" or h > m / 8.0:  # δ kernel, or nodes too coarse: chi-square skewness
        return k1, k2, math.sqrt(8.0 * k2 / (2.0 * k1 * k1))
    lags = h * np.arange(-(p - 1), p, dtype=float) if p < n_terms else np.arange(
        -(p - 1), p, dtype=float
    )
    col = d_lag(kernel, lags, m, m) * (h if p < n_terms else 1.0)
    idx = np.arange(p)
    c = col[(idx[:, None] - idx[None, :]) + p - 1]
    tr2 = float(np.sum(c * c))
    tr3 = float(np.sum((c @ c) * c))
    skew = 8.0 * tr3 / (2.0 * tr2) ** 1.5
    return k1, k2, skew


def edf_exact(alpha: int, n_samples: int, m: int) -> float:
    """EDF 2κ1²/κ2 of the overlapping AVAR for sampled power-law noise ``alpha`` ∈ {2, 0, -1,
    -2} (exact sum; flicker PM α = 1 uses :func:`edf_greenhall`). Clipped to ≥ 1."""
    if alpha == 1 or alpha not in _KERNEL_OF_ALPHA:
        return edf_greenhall(int(alpha), n_samples + 1, m)
    k1, k2, _ = _pure_cumulants(_KERNEL_OF_ALPHA[alpha], int(n_samples), int(m))
    return max(1.0, 2.0 * k1 * k1 / k2)


def avar_ci(
    avar: float, alpha: int, n_samples: int, m: int, confidence: float
) -> tuple[float, float, float]:
    """(EDF, low, high) two-sided AVAR bounds (g²) at ``confidence`` for one estimate.

    The estimator's distribution is approximated by a shifted chi-square a + b·χ²_ν' matching
    its first three cumulants (Pearson 1959); with skewness unavailable (Q, flicker PM) or
    ν' > 1e4, plain chi-square on the EDF."""
    edf = edf_exact(alpha, n_samples, m)
    tail = (1.0 - confidence) / 2.0
    skew = 0.0
    if alpha in _KERNEL_OF_ALPHA and alpha != 1:
        skew = _pure_cumulants(_KERNEL_OF_ALPHA[alpha], int(n_samples), int(m))[2]
    if skew > 0 and 8.0 / skew**2 < 1e4:
        nu = 8.0 / skew**2
        rel_sd = math.sqrt(2.0 / edf)  # sd of the estimate / its mean
        b = rel_sd / math.sqrt(2.0 * nu)
        a = 1.0 - b * nu
        q_lo = a + b * float(chi2.ppf(tail, nu))
        q_hi = a + b * float(chi2.ppf(1.0 - tail, nu))
        if q_lo > 0:
            return edf, avar / q_hi, avar / q_lo
    return edf, avar * edf / float(chi2.ppf(1.0 - tail, edf)), avar * edf / float(
        chi2.ppf(tail, edf)
    )
