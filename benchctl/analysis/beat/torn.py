"""Torn-read detector: samples whose low and high bytes come from different sensor updates.

In ``pair`` read mode DATAx0 (low byte) and DATAx1 (high byte) are read in two SPI transactions;
an update landing between them yields ``hi(new) | lo(old)``: when old and new lie on both sides
of a byte boundary (y near 0 g crosses 0x00/0xFF all the time) the sample jumps by ≈ ±256 LSB.

Rule (static records, samples in LSB): a sample is *torn* when it differs from the median of the
31 samples centred on it by 128…384 LSB. Only samples that differ from a neighbour by ≥ 128 LSB
are examined (cheap for 10⁸ samples). The median, not the neighbours, is the reference because
torn reads come in bursts (at read/update rate ratios near 1 the read instant drifts slowly
through the update edge, so several consecutive frames straddle it) and, when reads are slower
than updates, the neighbours belong to other updates. A torn sample's bytes are a mix of two
updates' bytes; its low byte is the older update's when the low byte is read first.

Rates: per frame = count / n_samples; per second = count × frame rate / n_samples.
Repair (used before run counting and, by default, before PSD/Allan): a torn sample is replaced
by the previous untorn sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from benchctl.analysis._base import DEFAULT_CHUNK, Result, SampleSource

MAX_INDICES = 10_000
HALF_WINDOW = 15  # median over 2·15 + 1 = 31 samples
JUMP_MIN_LSB = 128
JUMP_MAX_LSB = 384


def torn_mask(samples: np.ndarray) -> np.ndarray:
    """Boolean mask of torn samples in an integer LSB array (rule in the module docstring)."""
    v = np.asarray(samples)
    v = v.astype(np.int32) if v.dtype.itemsize <= 2 else v.astype(np.int64)
    out = np.zeros(v.size, dtype=bool)
    if v.size < 3:
        return out
    d = np.abs(np.diff(v)) >= JUMP_MIN_LSB
    cand = np.flatnonzero(np.concatenate(([False], d)) | np.concatenate((d, [False])))
    if cand.size == 0:
        return out
    win = np.clip(cand[:, None] + np.arange(-HALF_WINDOW, HALF_WINDOW + 1), 0, v.size - 1)
    dev = np.abs(v[cand] - np.median(v[win], axis=1))
    out[cand[(dev >= JUMP_MIN_LSB) & (dev <= JUMP_MAX_LSB)]] = True
    return out


def repair(samples: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """int64 copy with every torn sample replaced by the previous untorn one (forward fill)."""
    v = np.asarray(samples).astype(np.int64)
    if not mask.any():
        return v
    idx = np.where(mask, 0, np.arange(v.size))
    np.maximum.accumulate(idx, out=idx)
    out = v[idx]
    if mask[0]:  # leading torn samples: use the first untorn one
        first = int(np.argmin(mask))
        out[: first] = v[first]
    return out


def masked_window(
    source: SampleSource, start: int, stop: int, torn_idx: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """``(samples, torn mask)`` of ``source[start:stop]`` classified with full context.

    ``torn_idx``: precomputed sorted torn indices (:func:`torn_indices`) to skip the rule.
    """
    if torn_idx is not None:
        block = np.asarray(source[start:stop])
        mask = np.zeros(block.size, dtype=bool)
        a, b = np.searchsorted(torn_idx, [start, stop])
        mask[torn_idx[a:b] - start] = True
        return block, mask
    n = len(source)
    lo = max(0, start - HALF_WINDOW)
    hi = min(n, stop + HALF_WINDOW)
    block = np.asarray(source[lo:hi])
    mask = torn_mask(block)
    a = start - lo
    return block[a : a + (stop - start)], mask[a : a + (stop - start)]


def torn_indices(source: SampleSource, chunk: int = DEFAULT_CHUNK) -> np.ndarray:
    """Sorted indices (int64) of every torn sample of an LSB source."""
    n = len(source)
    out = [np.flatnonzero(masked_window(source, a, min(a + chunk, n))[1]) + a
           for a in range(0, n, chunk)]
    return np.concatenate(out) if out else np.zeros(0, dtype=np.int64)


class RepairedSource:
    """Sliceable view of an LSB source with torn samples repaired (see :func:`repair`).

    ``torn_idx``: precomputed :func:`torn_indices` (else classified on every read)."""

    def __init__(self, source: SampleSource, torn_idx: np.ndarray | None = None) -> None:
        self._src = source
        self._idx = torn_idx

    def __len__(self) -> int:
        return len(self._src)

    def __getitem__(self, key: slice) -> np.ndarray:
        start, stop, _ = key.indices(len(self._src))
        lo = max(0, start - 64)
        block, mask = masked_window(self._src, lo, stop, self._idx)
        return repair(block, mask)[start - lo :]


class TornEventSource:
    """Sliceable 0/1 float series marking torn samples of an LSB source (for Welch)."""

    def __init__(self, source: SampleSource, torn_idx: np.ndarray | None = None) -> None:
        self._src = source
        self._idx = torn_idx

    def __len__(self) -> int:
        return len(self._src)

    def __getitem__(self, key: slice) -> np.ndarray:
        start, stop, _ = key.indices(len(self._src))
        return masked_window(self._src, start, stop, self._idx)[1].astype(np.float64)


@dataclass(frozen=True)
class TornReads(Result):
    """Torn-read count and rates. ``indices``: sample indices (first ``MAX_INDICES``)."""

    count: int
    n_samples: int
    per_frame: float
    per_s: float | None
    indices: np.ndarray


def detect_torn(
    source: SampleSource,
    frame_rate_hz: float | None = None,
    chunk: int = DEFAULT_CHUNK,
    torn_idx: np.ndarray | None = None,
) -> TornReads:
    """Count torn reads in integer LSB samples; ``frame_rate_hz`` (MCU frames/s) gives ``per_s``.

    ``torn_idx``: precomputed :func:`torn_indices` (then ``source`` is only measured)."""
    n = len(source)
    if torn_idx is not None:
        pf = torn_idx.size / n if n else 0.0
        return TornReads(
            count=int(torn_idx.size), n_samples=n, per_frame=pf,
            per_s=pf * frame_rate_hz if frame_rate_hz else None,
            indices=torn_idx[:MAX_INDICES].copy(),
        )
    count = 0
    idx: list[np.ndarray] = []
    kept = 0
    for a in range(0, n, chunk):
        b = min(a + chunk, n)
        _, mask = masked_window(source, a, b)
        sel = np.flatnonzero(mask) + a
        count += sel.size
        if kept < MAX_INDICES and sel.size:
            take = sel[: MAX_INDICES - kept]
            idx.append(take)
            kept += take.size
    per_frame = count / n if n else 0.0
    return TornReads(
        count=count,
        n_samples=n,
        per_frame=per_frame,
        per_s=per_frame * frame_rate_hz if frame_rate_hz else None,
        indices=np.concatenate(idx) if idx else np.zeros(0, dtype=np.int64),
    )
