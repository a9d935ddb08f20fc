"""Greenhall's general EDF algorithm for the overlapping Allan variance (Greenhall & Riley
2003, "Uncertainty of stability variances based on finite differences"; NIST SP 1065 §5.2.4):
the τ0-prefiltered continuous phase model, used for flicker PM (α = +1) where the exact
sampled-process sums of :mod:`benchctl.analysis.allan.edf` have no kernel, and as the
reference they are tested against.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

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
