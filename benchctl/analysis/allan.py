"""Overlapping Allan variance of acceleration samples, τ grids, EDF and confidence intervals.

Definitions (NIST SP 1065 eq. 11, IEEE Std 952): for samples ``y_k`` in g at rate ``fs`` (Hz),
phase ``x_k = Σ_{j<k} (y_j - ȳ) / fs`` (x_0 = 0, N+1 points), ``τ = m / fs`` and

    AVAR(τ) = Σ_{i=0}^{N-2m} (x_{i+2m} - 2x_{i+m} + x_i)² / (2 τ² (N + 1 - 2m))      [g²]

(overlapping estimator, every start index). ADEV = √AVAR [g]. This is exactly
``allantools.oadev(y, rate=fs, data_type="freq", taus=m/fs)``.

Confidence intervals: chi-square with the equivalent degrees of freedom of the overlapping AVAR
for the noise type identified at each τ (SP 1065 Table 5 formulas by Howe, Allan & Barnes), the
type by the lag-1 autocorrelation method (Riley & Greenhall 2004) on the non-overlapping
τ-averages; α = 2 white PM, 1 flicker PM, 0 white FM (white acceleration), -1 flicker FM
(bias instability), -2 random-walk FM (acceleration random walk).
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.stats import chi2

from benchctl.analysis._base import DEFAULT_CHUNK, Result, SampleSource, iter_blocks, source_mean
from benchctl.analysis._oadev_kernel import HAVE_NUMBA, phase_numba, ssq

TauGridKind = Literal["octave", "decade", "dense"]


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


def edf_oavar(alpha: int, n_phase: int, m: int) -> float:
    """EDF of the overlapping AVAR (SP 1065 Table 5); ``n_phase`` = N+1 phase points.

    Clipped to ≥ 1.
    """
    n = float(n_phase)
    if alpha >= 2:
        edf = (n + 1) * (n - 2 * m) / (2 * (n - m))
    elif alpha == 1:
        a = math.log((n - 1) / (2 * m)) if n - 1 > 2 * m else 0.0
        b = math.log((2 * m + 1) * (n - 1) / 4)
        edf = math.exp(math.sqrt(max(a * b, 0.0)))
    elif alpha == 0:
        edf = (3 * (n - 1) / (2 * m) - 2 * (n - 2) / n) * 4 * m**2 / (4 * m**2 + 5)
    elif alpha == -1:
        edf = 2 * (n - 2) / (2.3 * n - 4.9) if m == 1 else 5 * n**2 / (4 * m * (n + 3 * m))
    else:
        edf = (n - 2) / m * ((n - 1) ** 2 - 3 * m * (n - 1) + 4 * m**2) / (n - 3) ** 2
    return max(1.0, edf)


def identify_alpha(
    x: np.ndarray, m: int, min_points: int = 32, max_points: int = 1 << 17
) -> int | None:
    """Power-law exponent α of the noise at averaging factor ``m`` (lag-1 ACF method).

    Uses the non-overlapping τ-averages ``z_k = (x[(k+1)m] - x[km]) / (m/fs)`` (the fs factor
    cancels), at most the first ``max_points`` of them (the identification is a coarse rounding;
    this bounds its cost on 10⁸-sample records). Returns ``None`` when fewer than
    ``min_points`` averages exist.
    """
    z = np.diff(x[: m * max_points + 1 : m])
    if z.size < min_points:
        return None
    d = 0
    while True:
        zc = z - z.mean()
        den = float(np.dot(zc, zc))
        r1 = float(np.dot(zc[:-1], zc[1:])) / den if den > 0 else 0.0
        delta = r1 / (1.0 + r1)
        if delta < 0.25 or d >= 2:
            p = -2.0 * (delta + d)
            return int(np.clip(round(p), -2, 2))
        z = np.diff(z)
        d += 1


@dataclass(frozen=True)
class AllanResult(Result):
    """Overlapping Allan variance of one record.

    ``tau_s`` s; ``avar_g2`` g²; ``adev_g`` g; ``ci_low_g``/``ci_high_g`` ADEV bounds in g at
    ``confidence`` (two-sided); ``edf`` equivalent degrees of freedom; ``alpha`` identified
    power-law exponent (-2…2) used for the EDF; ``n_terms`` second differences averaged.
    """

    fs_hz: float
    n_samples: int
    m: np.ndarray
    tau_s: np.ndarray
    avar_g2: np.ndarray
    adev_g: np.ndarray
    n_terms: np.ndarray
    alpha: np.ndarray
    edf: np.ndarray
    ci_low_g: np.ndarray
    ci_high_g: np.ndarray
    confidence: float
    grid: str


def oadev_from_phase(
    x: np.ndarray, fs_hz: float, ms: np.ndarray, backend: str = "auto", workers: int | None = None
) -> np.ndarray:
    """AVAR (g²) at averaging factors ``ms`` from a phase array (see :func:`phase_from_samples`).

    With the numba kernel (which releases the GIL) the τ values are spread over ``workers``
    threads (default: up to 2 CPUs); the numbers do not depend on it.
    """
    ms = [int(m) for m in ms]

    def one(m: int) -> float:
        n = x.shape[0] - 2 * m
        return ssq(x, m, backend) / (2.0 * n) / (m / fs_hz) ** 2 if n > 0 else float("nan")

    threads = workers if workers is not None else min(2, os.cpu_count() or 1)
    if threads > 1 and HAVE_NUMBA and backend != "numpy" and len(ms) > 1:
        order = sorted(range(len(ms)), key=lambda k: ms[k])  # similar costs; keep it simple
        with ThreadPoolExecutor(max_workers=threads) as pool:
            vals = list(pool.map(lambda k: one(ms[k]), order))
        out = np.empty(len(ms))
        out[order] = vals
        return out
    return np.array([one(m) for m in ms], dtype=float)


def allan(
    source: SampleSource,
    fs_hz: float,
    *,
    scale: float = 1.0,
    ms: np.ndarray | None = None,
    grid: TauGridKind = "octave",
    per_decade: int = 10,
    cap_fraction: float = 0.25,
    confidence: float = 0.683,
    backend: str = "auto",
    chunk: int = DEFAULT_CHUNK,
) -> AllanResult:
    """Overlapping AVAR of ``source`` (units × ``scale`` = g) sampled at ``fs_hz``.

    ``ms``: explicit averaging factors (else :func:`tau_grid` with ``grid``/``per_decade``/
    ``cap_fraction``). Confidence intervals: chi-square on EDF (see module docstring).
    """
    n = len(source)
    if ms is None:
        ms = tau_grid(n, grid, per_decade, cap_fraction)
        grid_name: str = grid
    else:
        ms = np.asarray(ms, dtype=np.int64)
        ms = ms[(ms >= 1) & (ms <= (n - 1) // 2)]
        grid_name = "explicit"
    x = phase_from_samples(source, fs_hz, scale, chunk, backend)
    avar = oadev_from_phase(x, fs_hz, ms, backend)
    alphas = np.zeros(len(ms), dtype=np.int64)
    edf = np.zeros(len(ms))
    last_alpha = 0
    for k, m in enumerate(ms):
        a = identify_alpha(x, int(m))
        if a is not None:
            last_alpha = a
        alphas[k] = last_alpha
        edf[k] = edf_oavar(last_alpha, n + 1, int(m))
    del x
    tail = (1.0 - confidence) / 2.0
    lo = avar * edf / chi2.ppf(1.0 - tail, edf)
    hi = avar * edf / chi2.ppf(tail, edf)
    return AllanResult(
        fs_hz=float(fs_hz),
        n_samples=n,
        m=ms,
        tau_s=ms / fs_hz,
        avar_g2=avar,
        adev_g=np.sqrt(avar),
        n_terms=n + 1 - 2 * ms,
        alpha=alphas,
        edf=edf,
        ci_low_g=np.sqrt(lo),
        ci_high_g=np.sqrt(hi),
        confidence=confidence,
        grid=grid_name,
    )
