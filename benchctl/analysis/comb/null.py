"""The comb detector's null model: tooth levels, Welch degrees of freedom, Gamma tails,
binomial tails and the whitened PSD (see :mod:`benchctl.analysis.comb.detect`, steps 1, 2 and 4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import special
from scipy.ndimage import maximum_filter1d, median_filter

from benchctl.analysis.spectrum.edf import welch_bin_dof
from benchctl.analysis.spectrum.welch import Psd

LEVEL_TAILS: tuple[float, ...] = (1e-2, 1e-3, 1e-4, 1e-6, 1e-9)
"""Per-bin null tail probabilities of the tooth levels."""
TOLERANCES_BINS: tuple[float, ...] = (0.5, 0.2)
"""Half-widths (bins) within which a refined tooth must sit on ``k·Δ`` for the line-set null."""
SUB_ALPHA = 1e-3
"""Significance of the power at sub-spacing positions that makes Δ/m the fundamental."""
SUB_COMPARABLE_DB = 6.0
"""New teeth at sub-spacing positions count within this many dB of the neighbouring teeth."""
_LN10 = math.log(10.0)


# --------------------------------------------------------------------------- null model


def welch_dof(psd: Psd) -> float:
    """Equivalent χ² degrees of freedom ν of one Welch bin (Welch 1967, overlap correlation;
    :func:`benchctl.analysis.spectrum.edf.welch_bin_dof`)."""
    return welch_bin_dof(psd.window, int(psd.nperseg), int(psd.noverlap), int(psd.n_segments))


_A_GRID = np.geomspace(0.2, 1e5, 400)
_Q_RATIO = special.gammaincinv(_A_GRID, 0.1) / special.gammaincinv(_A_GRID, 0.5)


def _shape_from_quantiles(y: np.ndarray) -> float:
    """Gamma shape whose 10 %/50 % quantile ratio matches ``y`` (lower half only: line-robust)."""
    q10, q50 = np.quantile(y, [0.1, 0.5])
    if not q50 > 0:
        return float(_A_GRID[0])
    ratio = q10 / q50
    return float(np.exp(np.interp(ratio, _Q_RATIO, np.log(_A_GRID))))


def gamma_isf(p: float, a: float) -> float:
    """x with P(Gamma(a, scale 1/a) > x) = p."""
    return float(special.gammainccinv(a, p) / a)


def log10_gamma_sf(x: np.ndarray, a: float) -> np.ndarray:
    """log10 P(Gamma(a, 1/a) > x), floored at 1e-300."""
    return np.log10(np.maximum(special.gammaincc(a, a * np.asarray(x, dtype=float)), 1e-300))


def log10_binom_sf_table(k_max: int, p: float) -> np.ndarray:
    """``T[M, n] = log10 P(Bin(M, p) ≥ n)`` for 0 ≤ n, M ≤ k_max (log space, no underflow)."""
    p = min(max(p, 1e-300), 1.0 - 1e-12)
    m = np.arange(k_max + 1)[:, None]
    j = np.arange(k_max + 1)[None, :]
    with np.errstate(invalid="ignore"):
        logpmf = (
            special.gammaln(m + 1) - special.gammaln(j + 1) - special.gammaln(m - j + 1)
            + j * math.log(p) + (m - j) * math.log1p(-p)
        )
    logpmf = np.where(j <= m, logpmf, -np.inf)
    # tail from the top: logsumexp over j' ≥ j
    rev = np.logaddexp.accumulate(logpmf[:, ::-1], axis=1)[:, ::-1]
    out = rev / _LN10
    out[:, 0] = 0.0
    return np.minimum(out, 0.0)


def log10_binom_sf(n: int, m: int, p: float) -> float:
    """log10 P(Bin(m, p) ≥ n); below 1e-300 the leading term P(Bin = n)."""
    if n <= 0:
        return 0.0
    if n > m:
        return -math.inf
    p = min(max(p, 1e-300), 1.0)
    v = float(special.betainc(n, m - n + 1, p))
    if v > 1e-300:
        return math.log10(v)
    logpmf = (
        special.gammaln(m + 1) - special.gammaln(n + 1) - special.gammaln(m - n + 1)
        + n * math.log(p) + (m - n) * math.log1p(-min(p, 1.0 - 1e-16))
    )
    return float(logpmf) / _LN10


@dataclass(frozen=True)
class Whitened:
    r: np.ndarray  # PSD / mean floor
    floor: np.ndarray  # mean floor, g²/Hz
    code: np.ndarray  # tooth level reached by each bin (0 … len(LEVEL_TAILS)), int8
    a: float  # Gamma shape of r under the null
    dof_welch: float
    lo: int  # first usable bin
    hi: int  # last usable bin


def whiten(psd: Psd, window_bins: int, f_max_hz: float | None) -> Whitened:
    p = np.maximum(np.asarray(psd.psd_g2_hz, dtype=float), np.finfo(float).tiny)
    nb = p.size
    lo = 2
    hi = nb - 2
    if f_max_hz is not None:
        hi = min(hi, math.floor(f_max_hz / psd.resolution_hz))
    if hi - lo < 16:
        raise ValueError(f"PSD too short for a comb search: {nb} bins")
    win = max(5, int(window_bins) | 1)
    nu_w = welch_dof(psd)
    a = nu_w / 2.0
    med = median_filter(p, size=win, mode="mirror")
    for _ in range(2):
        y = p / med
        a = min(nu_w / 2.0, _shape_from_quantiles(y[lo : hi + 1]))
        thr = gamma_isf(1e-3, a) / gamma_isf(0.5, a)  # in units of the median
        mask = maximum_filter1d((y > thr).astype(np.uint8), 5).astype(bool)
        med = median_filter(np.where(mask, med, p), size=win, mode="mirror")
    y = p / med
    a = min(nu_w / 2.0, _shape_from_quantiles(y[lo : hi + 1]))
    floor = med / gamma_isf(0.5, a)
    # the floor's own scatter (median of ~win/1.5 independent bins) widens the null
    var_floor = (math.pi / 2.0) / a / (win / 1.5)
    a_eff = 1.0 / (1.0 / a + var_floor)
    r = p / floor
    thresholds = np.array([gamma_isf(t, a_eff) for t in LEVEL_TAILS])
    code = np.searchsorted(thresholds, r, side="right").astype(np.int8)
    code[:lo] = 0
    code[hi + 1 :] = 0
    return Whitened(r=r, floor=floor, code=code, a=a_eff, dof_welch=nu_w, lo=lo, hi=hi)
