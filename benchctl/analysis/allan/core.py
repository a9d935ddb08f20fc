"""Overlapping Allan variance kernels: τ grids, the phase of acceleration samples and the
AVAR from the phase (g², τ in s); see :mod:`benchctl.analysis.allan.deviation` for the definitions.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from typing import Literal

import numpy as np

from benchctl.analysis._base import DEFAULT_CHUNK, SampleSource, iter_blocks, source_mean
from benchctl.analysis.allan.kernel import HAVE_NUMBA, phase_numba, ssq

TauGridKind = Literal["octave", "decade", "dense"]
THREAD_MIN_POINTS = 1 << 18
"""Phase length below which :func:`oadev_from_phase` uses one thread by default."""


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
    """Phase ``x`` (N+1 points, units g·s): cumulative sum of ``scale·y - mean`` divided by fs.

    Built block by block (one float64 array of N+1 values; blocks converted on their own).
    """
    n = len(source)
    mean = source_mean(source, chunk) * scale
    x = np.empty(n + 1)
    x[0] = 0.0
    dt = 1.0 / fs_hz
    for a, block in iter_blocks(source, chunk):
        seg = x[a + 1 : a + 1 + block.size]
        if phase_numba is not None and backend != "numpy":
            phase_numba(block, float(scale), float(mean), dt, seg, float(x[a]))  # one fused pass
            continue
        np.multiply(block, scale, out=seg, casting="unsafe")
        seg -= mean
        np.cumsum(seg, out=seg)
        seg *= dt
        seg += x[a]
    return x


def oadev_from_phase(
    x: np.ndarray, fs_hz: float, ms: np.ndarray, backend: str = "auto", workers: int | None = None
) -> np.ndarray:
    """AVAR (g²) at averaging factors ``ms`` from a phase array (see :func:`phase_from_samples`).

    With the numba kernel (which releases the GIL) the τ values are spread over ``workers``
    threads (default: up to 2 CPUs, and one for phases shorter than :data:`THREAD_MIN_POINTS`,
    where starting threads costs more than it saves); the numbers do not depend on it.
    """
    ms = [int(m) for m in ms]

    def one(m: int) -> float:
        n = x.shape[0] - 2 * m
        return ssq(x, m, backend) / (2.0 * n) / (m / fs_hz) ** 2 if n > 0 else float("nan")

    threads = workers if workers is not None else min(2, os.cpu_count() or 1)
    if workers is None and x.shape[0] < THREAD_MIN_POINTS:
        threads = 1
    if threads > 1 and HAVE_NUMBA and backend != "numpy" and len(ms) > 1:
        order = sorted(range(len(ms)), key=lambda k: ms[k])  # similar costs; keep it simple
        with ThreadPoolExecutor(max_workers=threads) as pool:
            vals = list(pool.map(lambda k: one(ms[k]), order))
        out = np.empty(len(ms))
        out[order] = vals
        return out
    return np.array([one(m) for m in ms], dtype=float)
