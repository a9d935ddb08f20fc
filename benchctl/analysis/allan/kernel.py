"""Sum of squared second differences of the phase: the inner loop of the overlapping AVAR, and
the fused phase build.

``ssq(x, m) = Σ_{i=0}^{len(x)-2m-1} (x[i+2m] - 2 x[i+m] + x[i])²`` for a float64 phase array
(x in g·s, result in g²·s²).

Two interchangeable backends with the same numbers (to summation-order rounding, ~1e-14):

* ``numba`` (used when numba is importable). The loop runs over three *slice views*
  ``a = x[2m:], b = x[m:], c = x[:n]`` indexed by the range variable, so the compiler sees
  three contiguous unit-stride streams with provably non-negative indices and emits wide
  vector loads and a vector reduction (``<4 x double>`` with AVX, ``<2 x double>`` on the
  baseline x86-64 target; tests/test_allan_kernel.py reads the generated LLVM IR). The
  indexed form ``x[i+2m] - 2x[i+m] + x[i]`` needs a negative-index wrap-around per load and is
  compiled to scalar loads (≈ 6× slower). Only the sum is reassociated (``reassoc``/``nsz``/
  ``contract`` fast-math flags; NaN and inf propagate). For ``m ≥ WALK_M`` the three streams
  no longer share the cache (reuse distance 16·m bytes), so the ``(len/m, m)`` view is walked
  column-block by column-block: every element is loaded from memory once, by the same
  vectorised loop over views of ``WALK_COLS`` elements.
* ``numpy``: cache-sized blocks (no full-length temporaries): the lag-m difference of a block
  once, its lag-m difference, one dot product; for ``m ≥ WALK_M`` the same column walk on the
  2-D view. benchmarks/bench_oadev.py prints its ratio to numba (docs/analysis/allan.md).

The phase build reads each sample block once (one pass, :func:`phase_block`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

BLOCK = 1 << 13  # numpy: elements per block (three 64 KiB buffers stay in L2)
WALK_M = 1 << 15  # m from which the kernels walk columns of the (len/m, m) view
WALK_COLS = 1 << 11  # numba: columns per block of the walk (3 × 16 KiB segments in L1/L2)


def ssq_numpy(x: np.ndarray, m: int) -> float:
    """Σ (x[i+2m] - 2x[i+m] + x[i])² with numpy, in cache-sized blocks (x in g·s)."""
    n = x.shape[0] - 2 * m
    if n <= 0:
        return float("nan")
    if m >= WALK_M:
        return _ssq_numpy_walk(x, m, n)
    s = 0.0
    d = np.empty(BLOCK + m)
    v = np.empty(BLOCK)
    for a in range(0, n, BLOCK):
        ln = min(BLOCK, n - a)
        dd = d[: ln + m]
        np.subtract(x[a + m : a + ln + 2 * m], x[a : a + ln + m], out=dd)  # lag-m difference
        vv = v[:ln]
        np.subtract(dd[m:], dd[:ln], out=vv)  # its lag-m difference: the second difference
        s += float(np.dot(vv, vv))
    return s


def _ssq_numpy_walk(x: np.ndarray, m: int, n: int) -> float:
    """Large m: walk the ``(len/m, m)`` view column-block by column-block. Down a column block
    the lag-m difference of one row is the previous row's next one, so each step is one new
    difference, one subtraction and one dot product, and each element is read from memory
    once."""
    s = 0.0
    bufs = (np.empty(BLOCK), np.empty(BLOCK))
    v = np.empty(BLOCK)
    for c0 in range(0, m, BLOCK):
        w = min(BLOCK, m - c0)
        prev, nxt = bufs[0][:w], bufs[1][:w]
        np.subtract(x[c0 + m : c0 + m + w], x[c0 : c0 + w], out=prev)
        lo = c0
        while lo < n:
            ln = min(w, n - lo)
            nn = nxt[:ln]
            np.subtract(x[lo + 2 * m : lo + ln + 2 * m], x[lo + m : lo + ln + m], out=nn)
            vv = v[:ln]
            np.subtract(nn, prev[:ln], out=vv)
            s += float(np.dot(vv, vv))
            prev, nxt = nxt, prev
            lo += m
    return s


def phase_numpy(
    block: np.ndarray, scale_dt: float, mean_dt: float, out: np.ndarray, x0: float
) -> None:
    """``out[i] = x0 + Σ_{j≤i} (block[j]·scale_dt - mean_dt)`` (g·s), in cache-sized pieces
    so the four numpy operations share one pass over memory."""
    acc = x0
    for a in range(0, block.shape[0], BLOCK):
        seg = out[a : a + BLOCK]
        np.multiply(block[a : a + BLOCK], scale_dt, out=seg, casting="unsafe")
        seg -= mean_dt
        np.cumsum(seg, out=seg)
        seg += acc
        acc = float(seg[-1])


_FLAGS = {"reassoc", "nsz", "contract"}  # reassociate the sum only: NaN/inf still propagate


def _make_numba() -> tuple[Callable[[np.ndarray, int], float], Callable[..., None]] | None:
    try:
        import numba
    except ImportError:
        return None

    @numba.njit(cache=True, fastmath=_FLAGS, nogil=True)
    def _ssq_views(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:  # pragma: no cover
        s = 0.0
        for i in range(a.shape[0]):
            v = a[i] - 2.0 * b[i] + c[i]
            s += v * v
        return s

    @numba.njit(cache=True, fastmath=_FLAGS, nogil=True)
    def ssq_numba(x: np.ndarray, m: int) -> float:  # pragma: no cover - compiled
        n = x.shape[0] - 2 * m
        if n <= 0:
            return np.nan
        if m < WALK_M:
            return _ssq_views(x[2 * m : 2 * m + n], x[m : m + n], x[:n])
        s = 0.0
        for r0 in range(0, m, WALK_COLS):
            r1 = min(r0 + WALK_COLS, m)
            lo = r0
            while lo < n:  # rows of the view: x[lo], x[lo+m], x[lo+2m] are cached for the next
                hi = min(lo - r0 + r1, n)
                s += _ssq_views(x[lo + 2 * m : hi + 2 * m], x[lo + m : hi + m], x[lo:hi])
                lo += m
        return s

    @numba.njit(cache=True, nogil=True)
    def phase_numba(
        block: np.ndarray, scale_dt: float, mean_dt: float, out: np.ndarray, x0: float
    ) -> None:  # pragma: no cover - compiled
        acc = x0
        for i in range(block.shape[0]):
            acc += block[i] * scale_dt - mean_dt
            out[i] = acc

    return ssq_numba, phase_numba


_compiled = _make_numba()
ssq_numba: Callable[[np.ndarray, int], float] | None = None if _compiled is None else _compiled[0]
phase_numba: Callable[..., None] | None = None if _compiled is None else _compiled[1]
HAVE_NUMBA = ssq_numba is not None


def _use_numba(backend: str) -> bool:
    if backend not in ("auto", "numba", "numpy"):
        raise ValueError(f"unknown backend {backend!r} (allowed: auto, numba, numpy)")
    if backend == "numba" and not HAVE_NUMBA:
        raise RuntimeError("numba backend requested but numba is not installed")
    return HAVE_NUMBA and backend != "numpy"


def ssq(x: np.ndarray, m: int, backend: str = "auto") -> float:
    """Σ (x[i+2m] - 2x[i+m] + x[i])² (g²·s²; NaN when 2m ≥ len(x)); ``backend`` in
    {"auto", "numba", "numpy"}."""
    if not _use_numba(backend):
        return ssq_numpy(x, m)
    assert ssq_numba is not None
    return float(ssq_numba(x, int(m)))


def phase_block(
    block: np.ndarray,
    scale_dt: float,
    mean_dt: float,
    out: np.ndarray,
    x0: float,
    backend: str = "auto",
) -> None:
    """Write ``out[i] = x0 + Σ_{j≤i} (block[j]·scale_dt - mean_dt)`` (one pass over ``block``,
    any numeric dtype; ``scale_dt`` g·s per unit, ``mean_dt`` g·s)."""
    if _use_numba(backend):
        assert phase_numba is not None
        phase_numba(block, float(scale_dt), float(mean_dt), out, float(x0))
    else:
        phase_numpy(block, scale_dt, mean_dt, out, x0)
