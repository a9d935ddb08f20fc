"""Overlapping Allan variance kernels: τ grids, the phase of acceleration samples and the
AVAR from the phase (g², τ in s); see :mod:`benchctl.analysis.allan.deviation` for the definitions.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from typing import Literal

import numpy as np

from benchctl.analysis._base import DEFAULT_CHUNK, SampleSource, iter_blocks
from benchctl.analysis.allan.kernel import phase_block, ssq

TauGridKind = Literal["octave", "decade", "dense"]
THREAD_MIN_POINTS = 1 << 18
"""Phase length below which :func:`oadev_from_phase` uses one thread by default."""
MEAN_LEAD = 1 << 16  # samples whose mean is removed while integrating (see phase_from_samples)


def tau_grid(
    n_samples: int,
    kind: TauGridKind = "octave",
    per_decade: int = 10,
    cap_fraction: float = 0.25,
    m_min: int = 1,
) -> np.ndarray:
    """Averaging factors ``m`` (int64, ascending, unique), τ = m / fs.

    ``octave``: 1, 2, 4, …; ``decade``: 1, 2, 4, 10, 20, 40, … (allantools' "decade");
    ``dense``: ``per_decade`` log-spaced values per decade, rounded, unique.
    Capped at ``m ≤ cap_fraction · n_samples`` (default N/4) and always ``m ≤ (N-1)/2``.
    """
    if n_samples < 3:
        return np.zeros(0, dtype=np.int64)
    m_max = min(int(cap_fraction * n_samples), (n_samples - 1) // 2)
    if m_max < 1:
        return np.zeros(0, dtype=np.int64)
    if kind == "octave":
        ms = 2 ** np.arange(0, int(math.log2(m_max)) + 1)
    elif kind == "decade":
        dec = 10 ** np.arange(0, int(math.log10(m_max)) + 1)
        ms = np.concatenate([dec, 2 * dec, 4 * dec])
    elif kind == "dense":
        k = max(1, math.ceil(math.log10(max(m_max, 1)) * per_decade))
        ms = np.round(np.logspace(0, math.log10(m_max), k + 1))
    else:
        raise ValueError(f"unknown tau grid {kind!r} (allowed: octave, decade, dense)")
    ms = np.unique(ms.astype(np.int64))
    return ms[(ms >= max(1, m_min)) & (ms <= m_max)]


def phase_from_samples(
    source: SampleSource,
    fs_hz: float,
    scale: float = 1.0,
    chunk: int = DEFAULT_CHUNK,
    backend: str = "auto",
) -> np.ndarray:
    """Phase ``x`` (N+1 points, g·s): ``x_0 = 0``, ``x_k = Σ_{j<k} (scale·y_j - μ₀) / fs``.

    One pass over the source: each block is read once and integrated by one fused loop
    (:func:`~benchctl.analysis.allan.kernel.phase_block`). ``μ₀`` is the mean of the first
    ``min(chunk, MEAN_LEAD)`` samples, not of the whole record (which would need a second
    pass): the rest of the mean, ``μ - μ₀``, is a straight line ``-(μ - μ₀)·k/fs`` in ``x``,
    which every quantity computed from the phase cancels exactly (second differences, the
    detrended lag-1 averages of the noise identification). ``|x|`` stays of the size it has
    with μ removed unless the first samples sit apart from the rest (a warm-up offset): then
    it grows to ``|μ - μ₀|·T`` and each point carries ≈ 1e-16·|x| more rounding. The AVAR
    equals allantools' (which removes μ) to ≤ 1e-9 relative, a 10 mg warm-up offset included
    (tests/test_allan_kernel.py).
    """
    n = len(source)
    if n == 0:
        raise ValueError("empty sample source")
    x = np.empty(n + 1)
    x[0] = 0.0
    dt = 1.0 / fs_hz
    mean_dt: float | None = None
    for a, block in iter_blocks(source, chunk):
        if mean_dt is None:
            mean_dt = float(np.mean(block[:MEAN_LEAD], dtype=np.float64)) * scale * dt
        phase_block(block, scale * dt, mean_dt, x[a + 1 : a + 1 + block.size], float(x[a]), backend)
    return x


def oadev_from_phase(
    x: np.ndarray, fs_hz: float, ms: np.ndarray, backend: str = "auto", workers: int | None = None
) -> np.ndarray:
    """AVAR (g²) at averaging factors ``ms`` from a phase array (see :func:`phase_from_samples`).

    The τ values are spread over ``workers`` threads (default: up to 2 CPUs, and one for
    phases shorter than :data:`THREAD_MIN_POINTS`, where starting threads costs more than it
    saves; both kernels release the GIL: numba ``nogil``, numpy in its ufuncs and dot
    products); the numbers do not depend on it.
    """
    ms = [int(m) for m in ms]

    def one(m: int) -> float:
        n = x.shape[0] - 2 * m
        return ssq(x, m, backend) / (2.0 * n) / (m / fs_hz) ** 2 if n > 0 else float("nan")

    threads = workers if workers is not None else min(2, os.cpu_count() or 1)
    if workers is None and x.shape[0] < THREAD_MIN_POINTS:
        threads = 1
    if threads > 1 and len(ms) > 1:
        order = sorted(range(len(ms)), key=lambda k: ms[k])  # similar costs; keep it simple
        with ThreadPoolExecutor(max_workers=threads) as pool:
            vals = list(pool.map(lambda k: one(ms[k]), order))
        out = np.empty(len(ms))
        out[order] = vals
        return out
    return np.array([one(m) for m in ms], dtype=float)
