"""Numerical kernels of the torn-event beat estimator (:mod:`benchctl.analysis.beat.estimate`).

Fold y (cycles per frame, 0…0.5]: the phase of frame k is frac(k·y). All functions are pure;
event arrays are sorted int64 frame indices.
"""

from __future__ import annotations

import math

import numpy as np

MAX_CANDIDATES = 48
CANDIDATE_FRACTION = 0.3
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


def coherence(k: np.ndarray, y: np.ndarray, span: int | None = None) -> np.ndarray:
    """Circular statistic |Σ_j e^{2πi k_j y}| / N for each fold in ``y`` (events ``k``).

    ``span`` (frames, all k < span): subtract the series mean, i.e. the DTFT of the
    mean-removed 0/1 series — free of leakage from 0 (for significance); without: the plain
    concentration of the phases frac(k·y) (for ranking folds: it never exceeds 1)."""
    n = k.size
    kc = k.astype(np.float64) - (0.5 * span if span else float(k.mean()) if n else 0.0)
    yy = np.atleast_1d(np.asarray(y, dtype=np.float64))
    s = np.exp(2j * np.pi * np.outer(yy, kc)).sum(axis=1)
    if span:
        with np.errstate(divide="ignore", invalid="ignore"):
            d = np.where(np.abs(np.sin(np.pi * yy)) > 1e-15,
                         np.sin(np.pi * span * yy) / np.sin(np.pi * yy), float(span))
        s -= (n / span) * np.exp(-1j * np.pi * yy) * d
    return np.abs(s) / max(n, 1)


def golden_max(k: np.ndarray, lo: np.ndarray, hi: np.ndarray,
               iters: int = 18) -> tuple[np.ndarray, np.ndarray]:
    """Maximise the plain coherence on [lo, hi] per candidate (vectorised golden section):
    (y, coherence)."""
    a, b = lo.copy(), hi.copy()
    c = b - _GOLDEN * (b - a)
    d = a + _GOLDEN * (b - a)
    fc, fd = coherence(k, c), coherence(k, d)
    for _ in range(iters):
        left = fc > fd  # the maximum is in [a, d]
        b = np.where(left, d, b)
        a = np.where(left, a, c)
        c_new = np.where(left, b - _GOLDEN * (b - a), d)
        d_new = np.where(left, c, a + _GOLDEN * (b - a))
        fe = coherence(k, np.where(left, c_new, d_new))
        fc, fd = np.where(left, fe, fd), np.where(left, fc, fe)
        c, d = c_new, d_new
    y = 0.5 * (a + b)
    return y, coherence(k, y)


def wrapped_phases(k: np.ndarray, y: float) -> tuple[np.ndarray, float, np.ndarray]:
    """(residual phases about the circular mean, that mean, inlier mask) of frac(k·y)."""
    ph = np.mod(k * y, 1.0)
    centre = float(np.angle(np.exp(2j * np.pi * ph).mean()) / (2 * np.pi))
    r = np.mod(ph - centre + 0.5, 1.0) - 0.5
    med = float(np.median(r))
    return r, centre, np.abs(r - med) <= max(0.02, 7.4 * float(np.median(np.abs(r - med))))


def fold_width(k: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Robust cluster width per fold (cycles): median |r − median(r)| of the phases frac(k·y)
    about their circular mean — n × larger at the n-th harmonic, hardly moved by outliers."""
    kf = k.astype(np.float64)
    out = np.empty(len(ys))
    for i, y in enumerate(np.asarray(ys, dtype=np.float64)):
        r = wrapped_phases(kf, float(y))[0]
        out[i] = float(np.median(np.abs(r - np.median(r))))
    return out


def phase_fit(
    k: np.ndarray, y: float, span_start: int, n_frames: int
) -> tuple[float, float, float, float, float]:
    """Phase-connected least squares of the fold on spans growing ×4.

    Returns (y, stderr of y, cluster centre, lowest and highest phase of the cluster about it:
    :func:`cluster_extent`), phases in cycles of frac(k·y)."""
    span = max(span_start, 1)
    stderr = math.inf
    while True:
        sel = k[: int(np.searchsorted(k, span))].astype(np.float64)
        dk = sel - sel.mean() if sel.size else sel
        for _ in range(3):
            if sel.size < 3:
                break
            r, _, keep = wrapped_phases(sel, y)
            dkk, rk = dk[keep], r[keep]
            s2 = float((dkk * dkk).sum())
            if rk.size < 3 or s2 <= 0:
                break
            slope = float((dkk * (rk - rk.mean())).sum() / s2)
            y -= slope
            res = rk - rk.mean() - slope * dkk
            stderr = math.sqrt(float((res * res).sum()) / max(1, rk.size - 2) / s2)
        if span >= n_frames:
            break
        span = min(n_frames, span * 4)
    r, centre, keep = wrapped_phases(k.astype(np.float64), y)
    lo, hi = cluster_extent(r[keep] if keep.sum() >= 3 else r, r)
    return y, stderr, centre, lo, hi


def cluster_extent(r_in: np.ndarray, r_all: np.ndarray, bins: int = 200) -> tuple[float, float]:
    """(lowest, highest) phase of the cluster about 0 (cycles). Without a background of
    spurious events (median count of ``bins`` phase bins over all events ``r_all`` = 0): the
    range of the inliers ``r_in``. With one: the contiguous bins around 0 above median + 5√median
    + 1, widened by one bin, and the range of the events inside."""
    h, edges = np.histogram(r_all, bins=bins, range=(-0.5, 0.5))
    floor = float(np.median(h))
    if floor == 0 or r_all.size < 4 * bins:
        return float(r_in.min()), float(r_in.max())
    dense = h > floor + 5.0 * math.sqrt(floor) + 1.0
    a = b = bins // 2
    while a > 0 and dense[a - 1]:
        a -= 1
    while b < bins - 1 and dense[b + 1]:
        b += 1
    sel = r_all[(r_all >= edges[max(0, a - 1)]) & (r_all <= edges[min(bins, b + 2)])]
    return (float(sel.min()), float(sel.max())) if sel.size else (0.0, 0.0)


def coarse_spectrum(k: np.ndarray, span: int) -> tuple[np.ndarray, np.ndarray]:
    """(fold grid, Rayleigh z) of the mean-subtracted 0/1 series of ``span`` frames, padded ×2."""
    size = 1 << max(4, math.ceil(math.log2(2 * span)))
    x = np.zeros(size)
    x[k] = 1.0
    x[:span] -= k.size / span
    z = np.abs(np.fft.rfft(x)) ** 2 / max(k.size, 1)
    return np.arange(z.size) / size, z


def strongest_peaks(z: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Indices of local maxima of ``z`` inside ``mask`` (≥ CANDIDATE_FRACTION of the largest)."""
    if z.size < 3 or not mask.any():
        return np.zeros(0, dtype=np.int64)
    inner = np.zeros(z.size, dtype=bool)
    inner[1:-1] = (z[1:-1] >= z[:-2]) & (z[1:-1] > z[2:])
    idx = np.flatnonzero(inner & mask)
    if idx.size == 0:
        return idx
    idx = idx[z[idx] >= CANDIDATE_FRACTION * z[idx].max()]
    return idx[np.argsort(z[idx])[::-1][:MAX_CANDIDATES]]
