"""Torn-read detector: samples whose low and high bytes come from different sensor updates.

In ``pair`` read mode DATAx0 (low byte) and DATAx1 (high byte) are read in two SPI transactions;
an update landing between them yields ``hi(new) | lo(old)`` (or the reverse), a spike of about
±256 LSB when the value crosses a byte boundary (y near 0 g crosses 0x00/0xFF all the time).

Rule (samples as 16-bit two's complement LSB; ``a, b, c`` = previous, this, next sample):
``b`` is torn when it differs from both neighbours by 128…384 LSB in magnitude and its bytes
are a mix of the neighbours': ``lo(b) = lo(a) and hi(b) = hi(c)`` or
``lo(b) = lo(c) and hi(b) = hi(a)``.
The first and last samples are never classified. Rates: per frame = count / n_samples, per
second = count · frame_rate / n_samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from benchctl.analysis._base import DEFAULT_CHUNK, Result, SampleSource

MAX_INDICES = 10_000


def torn_mask(samples: np.ndarray) -> np.ndarray:
    """Boolean mask (same length) of torn samples in an int LSB array (rule in module doc)."""
    s = np.asarray(samples)
    out = np.zeros(s.size, dtype=bool)
    if s.size < 3:
        return out
    v = s.astype(np.int64)
    u = (v & 0xFFFF).astype(np.uint16)
    a, b, c = v[:-2], v[1:-1], v[2:]
    ua, ub, uc = u[:-2], u[1:-1], u[2:]
    dab = np.abs(b - a)
    dcb = np.abs(b - c)
    big = (dab >= 128) & (dab <= 384) & (dcb >= 128) & (dcb <= 384)
    lo_a, lo_b, lo_c = ua & 0xFF, ub & 0xFF, uc & 0xFF
    hi_a, hi_b, hi_c = ua >> 8, ub >> 8, uc >> 8
    mix = ((lo_b == lo_a) & (hi_b == hi_c)) | ((lo_b == lo_c) & (hi_b == hi_a))
    out[1:-1] = big & mix
    return out


@dataclass(frozen=True)
class TornReads(Result):
    """Torn-read count and rates. ``indices``: sample indices (first ``MAX_INDICES``)."""

    count: int
    n_samples: int
    per_frame: float
    per_s: float | None
    indices: np.ndarray


def detect_torn(
    source: SampleSource, frame_rate_hz: float | None = None, chunk: int = DEFAULT_CHUNK
) -> TornReads:
    """Count torn reads in integer LSB samples; ``frame_rate_hz`` (MCU frames/s) gives ``per_s``."""
    n = len(source)
    count = 0
    idx: list[np.ndarray] = []
    kept = 0
    for a in range(0, n, chunk):
        lo = max(0, a - 1)
        hi = min(n, a + chunk + 1)
        block = np.asarray(source[lo:hi])
        mask = torn_mask(block)
        # classify only samples a … a+chunk-1 (interior of this window)
        sel = np.flatnonzero(mask) + lo
        sel = sel[(sel >= a) & (sel < min(a + chunk, n))]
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
