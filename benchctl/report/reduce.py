"""Reducing a spectrum to plot size without changing what it says.

A spectrum is reduced by **mean power** per bin: each output point is the bin's mean frequency
(Hz) and √(mean of ASD²) over the bin (the ASD unit, e.g. µg/√Hz), so a flat spectrum stays
flat at its own level however many input points a bin holds. (Keeping each bin's maximum
instead draws a white floor rising with frequency on a log axis, because high-frequency bins
hold more points.) Lines are shown where the frequency axis is linear and fine enough; the
reduction does not try to keep them.
"""

from __future__ import annotations

import numpy as np


def reduce_mean_power(
    f_hz: np.ndarray, asd: np.ndarray, n: int, log: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """At most ``n`` points: bins of equal width (``log=False``) or equal ratio (``log=True``,
    only f > 0 kept) over the sorted frequencies ``f_hz`` (Hz); per bin the mean frequency and
    √(mean ASD²). Returned unchanged when there are at most ``n`` points."""
    f = np.asarray(f_hz, dtype=float)
    a = np.asarray(asd, dtype=float)
    if f.size <= n:
        return f, a
    if log:
        pos = f > 0
        f, a = f[pos], a[pos]
        if f.size <= n:
            return f, a
        edges = np.geomspace(f[0], f[-1], n + 1)
    else:
        edges = np.linspace(f[0], f[-1], n + 1)
    idx = np.unique(np.clip(np.searchsorted(f, edges), 0, f.size))
    starts = idx[:-1][np.diff(idx) > 0]
    counts = np.diff(np.append(starts, f.size))
    mean_f = np.add.reduceat(f, starts) / counts
    mean_p = np.add.reduceat(a * a, starts) / counts
    return mean_f, np.sqrt(mean_p)


def mean_power_on_edges(f_hz: np.ndarray, asd: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """√(mean of ASD²) of the points of ``f_hz`` in each bin ``edges[i] ≤ f < edges[i+1]``
    (the ASD unit), NaN for a bin holding no point: several spectra on one frequency grid."""
    f = np.asarray(f_hz, dtype=float)
    a = np.asarray(asd, dtype=float)
    ok = np.isfinite(f) & np.isfinite(a)
    f, a = f[ok], a[ok]
    which = np.searchsorted(edges, f, side="right") - 1
    inside = (which >= 0) & (which < edges.size - 1)
    n = np.bincount(which[inside], minlength=edges.size - 1).astype(float)
    p = np.bincount(which[inside], weights=a[inside] ** 2, minlength=edges.size - 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, np.sqrt(p / np.maximum(n, 1)), np.nan)
