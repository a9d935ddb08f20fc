"""Noise-type identification at one τ by the lag-1 autocorrelation method (Riley & Greenhall
2004) on detrended τ-averages. Not used for the Allan intervals: it reads one type per τ and
is fooled by mixtures (white + random walk read as flicker where white carries > 97 % of the
AVAR); the intervals use the noise mixture of :mod:`benchctl.analysis.allan.mixture`.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Literal

import numpy as np

from benchctl.analysis.allan.edf import d_lag

TauGridKind = Literal["octave", "decade", "dense"]


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.einsum("i,i->", a, b))  # (np.dot goes through threaded BLAS: slower here)


def _lag1_r(z: np.ndarray) -> float:
    zc = z - z.mean()
    den = _dot(zc, zc)
    return _dot(zc[:-1], zc[1:]) / den if den > 0 else 0.0


def _detrend(z: np.ndarray) -> np.ndarray:
    """Remove the least-squares straight line (frequency drift) from ``z``."""
    t = np.arange(z.size, dtype=float)
    t -= t.mean()
    zc = z - z.mean()
    den = _dot(t, t)
    return zc - t * (_dot(t, zc) / den) if den > 0 else zc


def _lag1(
    x: np.ndarray, m: int, min_points: int, max_points: int
) -> tuple[float, int] | None:
    z = np.diff(x[: m * max_points + 1 : m])
    if z.size < min_points:
        return None
    z = _detrend(z)
    d = 0
    while True:
        r1 = _lag1_r(z)
        delta = r1 / (1.0 + r1)
        if delta < 0.25 or d >= 2:
            return -2.0 * (delta + d), d
        z = np.diff(z)
        d += 1


def lag1_alpha(
    x: np.ndarray, m: int, min_points: int = 32, max_points: int = 1 << 17
) -> float | None:
    """Unrounded power-law exponent α̂ = -2(δ + d) at averaging factor ``m`` (lag-1 ACF method,
    Riley & Greenhall 2004, frequency data).

    The non-overlapping τ-averages ``z_k ∝ x[(k+1)m] - x[km]`` (at most the first
    ``max_points``) are detrended (straight line removed: drift would read as random walk), then
    differenced (d ≤ 2 times) until δ = r₁/(1 + r₁) < 0.25. ``None`` with < ``min_points``
    averages.
    """
    out = _lag1(x, m, min_points, max_points)
    return None if out is None else out[0]


@lru_cache(maxsize=256)
def _d1_boundary(m: int) -> float:
    """α̂ boundary between flicker FM and random-walk FM after one difference (d = 1).

    Riley's rounding assumes the lag-1 ACFs of fractionally integrated processes; for
    τ-averaged FM noise the differenced averages are the non-overlapping Allan differences,
    whose lag-1 correlation D(m)/D(0) (covariance machinery below) is -0.217 for flicker FM
    (α̂ = -1.45) and 0 … 0.25 for random-walk FM (α̂ = -2.0 at m = 1 … -2.4 at m ≥ 16). The
    boundary is the midpoint of the two theoretical α̂ at this m."""
    vals = []
    for kernel in ("B", "K"):
        r = float(d_lag(kernel, np.array([float(m)]), m, m)[0])
        r /= float(d_lag(kernel, np.zeros(1), m, m)[0])
        vals.append(-2.0 * (r / (1.0 + r) + 1.0))
    return 0.5 * (vals[0] + vals[1])


def identify_alpha(
    x: np.ndarray, m: int, min_points: int = 32, max_points: int = 1 << 17
) -> int | None:
    """Power-law exponent α (-2…2) of frequency data at factor ``m`` from :func:`lag1_alpha`.

    d = 0 (no differencing needed): α = round(α̂) ∈ {0, 1, 2}; d = 1: flicker FM (-1) or
    random-walk FM (-2) split at the theoretical midpoint :func:`_d1_boundary`; d = 2: -2 (the
    AVAR of steeper noise is outside this model). ``None`` when fewer than ``min_points``
    averages exist.
    """
    out = _lag1(x, m, min_points, max_points)
    return None if out is None else _round_alpha(out[0], out[1], m)


def _round_alpha(p: float, d: int, m: int) -> int:
    if d == 0:
        return int(np.clip(round(p), 0, 2))
    if d == 1:
        return -1 if p > _d1_boundary(int(m)) else -2
    return -2
