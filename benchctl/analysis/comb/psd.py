"""The PSD a comb search needs: a Welch segment long enough that the smallest candidate
spacing spans enough bins (``comb_nperseg``), with enough averaged segments; frequencies in
Hz, PSD in g²/Hz.
"""

from __future__ import annotations

import math

from scipy.fft import next_fast_len

from benchctl.analysis._base import DEFAULT_CHUNK, SampleSource
from benchctl.analysis.spectrum.welch import Psd, welch_psd

# --------------------------------------------------------------------------- resolution


def _largest_fast_len(n: int) -> int:
    """Largest 5-smooth length ≤ n (fast FFT)."""
    m = max(1, int(n))
    while next_fast_len(m) != m:
        m -= 1
    return m


def comb_nperseg(
    n_samples: int,
    rate_hz: float,
    min_spacing_hz: float | None,
    *,
    bins_per_spacing: float = 16.0,
    min_segments: int = 4,
    overlap: float = 0.5,
    max_nperseg: int = 1 << 17,
    min_nperseg: int = 256,
) -> int:
    """Welch segment length (samples) for a comb search down to ``min_spacing_hz`` (Hz).

    The shortest segment that puts ``bins_per_spacing`` PSD bins in ``min_spacing_hz``, but no
    longer than leaves ``min_segments`` averaged segments (at ``overlap``) in ``n_samples`` nor
    ``max_nperseg``; ``min_spacing_hz=None`` → the longest allowed (finest resolution). The
    result is a fast FFT length ≥ ``min_nperseg`` (or the record length if shorter).
    """
    n = int(n_samples)
    if n < 8:
        raise ValueError(f"record too short for a PSD: {n} samples")
    cap = int(n / (1.0 + (min_segments - 1) * (1.0 - overlap)))
    cap = max(min(cap, int(max_nperseg), n), min(n, int(min_nperseg)))
    if min_spacing_hz is None or min_spacing_hz <= 0:
        return _largest_fast_len(cap)
    need = max(math.ceil(bins_per_spacing * rate_hz / min_spacing_hz), int(min_nperseg))
    need = next_fast_len(need)
    return need if need <= cap else _largest_fast_len(cap)


def fine_nperseg(n_samples: int, nperseg: int, *, gain: int = 4) -> int:
    """A Welch segment up to ``gain`` × ``nperseg`` and at most the record (a fast FFT length,
    samples): the finer PSD that resolves sub-spacings the comb PSD cannot."""
    return _largest_fast_len(min(int(n_samples), int(gain) * int(nperseg)))


def comb_psd(
    source: SampleSource,
    rate_hz: float,
    *,
    scale: float = 1.0,
    min_spacing_hz: float | None = None,
    bins_per_spacing: float = 16.0,
    min_segments: int = 4,
    overlap: float = 0.5,
    max_nperseg: int = 1 << 17,
    chunk: int = DEFAULT_CHUNK,
) -> Psd:
    """The Welch PSD (g²/Hz) used for the comb search: ``nperseg`` from :func:`comb_nperseg`."""
    nperseg = comb_nperseg(
        len(source), rate_hz, min_spacing_hz, bins_per_spacing=bins_per_spacing,
        min_segments=min_segments, overlap=overlap, max_nperseg=max_nperseg,
    )
    return welch_psd(source, rate_hz, scale=scale, nperseg=nperseg, overlap=overlap, chunk=chunk)
