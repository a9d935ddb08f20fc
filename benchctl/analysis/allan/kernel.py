"""Sum of squared second differences of the phase: the inner loop of the overlapping AVAR.

``ssq(x, m) = Σ_{i=0}^{len(x)-2m-1} (x[i+2m] - 2 x[i+m] + x[i])²`` for a float64 phase array.

Two interchangeable backends with the same numbers (to summation-order rounding, ~1e-14):

* ``numba`` (used when numba is importable): one fused pass per τ, vectorised reduction
  (``fastmath`` only reassociates the sum). Large ``m`` are walked column-block by column-block
  of the ``(len/m, m)`` view so each element is loaded once. This is what makes OADEV ≥ 5×
  faster than ``allantools.oadev`` (benchmarks/bench_oadev.py).
* ``numpy``: cache-sized blocks (no full-length temporaries); ~4× faster than allantools here.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

_BLOCK = 1 << 15


def ssq_numpy(x: np.ndarray, m: int) -> float:
    """Σ (x[i+2m] - 2x[i+m] + x[i])² with numpy, in cache-sized blocks."""
    n = x.shape[0] - 2 * m
    if n <= 0:
        return float("nan")
    s = 0.0
    if m <= _BLOCK:
        buf = np.empty(_BLOCK + m)
        vbuf = np.empty(_BLOCK)
        for a in range(0, n, _BLOCK):
            b = min(a + _BLOCK, n)
            ln = b - a
            d = buf[: ln + m]
            np.subtract(x[a + m : b + 2 * m], x[a : b + m], out=d)
            v = vbuf[:ln]
            np.subtract(d[m:], d[:ln], out=v)
            s += float(np.einsum("i,i->", v, v))
        return s
    vbuf = np.empty(_BLOCK)
    for a in range(0, n, _BLOCK):
        b = min(a + _BLOCK, n)
        v = vbuf[: b - a]
        np.subtract(x[a + 2 * m : b + 2 * m], x[a + m : b + m], out=v)
        v -= x[a + m : b + m]
        v += x[a:b]
        s += float(np.einsum("i,i->", v, v))
    return s


def _make_numba() -> Callable[[np.ndarray, int], float] | None:
    try:
        import numba
    except ImportError:
        return None

    @numba.njit(cache=True, fastmath=True, nogil=True)
    def ssq_numba(x: np.ndarray, m: int) -> float:  # pragma: no cover - compiled
        n = x.shape[0] - 2 * m
        if n <= 0:
            return np.nan
        s = 0.0
        if m <= 4096:
            for i in range(n):
                v = x[i + 2 * m] - 2.0 * x[i + m] + x[i]
                s += v * v
            return s
        rb = 1024
        for r0 in range(0, m, rb):
            r1 = min(r0 + rb, m)
            base = 0
            while base + r0 < n:
                hi = min(r1, n - base)
                acc = 0.0
                for r in range(r0, hi):
                    i = base + r
                    v = x[i + 2 * m] - 2.0 * x[i + m] + x[i]
                    acc += v * v
                s += acc
                base += m
        return s

    return ssq_numba  # type: ignore[no-any-return]


def _make_phase() -> Callable[..., None] | None:
    try:
        import numba
    except ImportError:
        return None

    @numba.njit(cache=True, nogil=True)
    def phase_numba(
        block: np.ndarray, scale: float, mean: float, dt: float, out: np.ndarray, x0: float
    ) -> None:  # pragma: no cover - compiled
        acc = x0
        for i in range(block.shape[0]):
            acc += (block[i] * scale - mean) * dt
            out[i] = acc

    return phase_numba  # type: ignore[no-any-return]


ssq_numba = _make_numba()
phase_numba = _make_phase()
HAVE_NUMBA = ssq_numba is not None


def ssq(x: np.ndarray, m: int, backend: str = "auto") -> float:
    """Dispatch: ``backend`` in {"auto", "numba", "numpy"}."""
    if backend == "numpy" or (backend == "auto" and ssq_numba is None):
        return ssq_numpy(x, m)
    if ssq_numba is None:
        raise RuntimeError("numba backend requested but numba is not installed")
    return float(ssq_numba(x, int(m)))
