"""Power spectral density (Welch), accumulated block by block.

Conventions: one-sided PSD in g²/Hz (``scipy.signal.welch``: Hann window, ``scaling="density"``,
``detrend=False`` after the record's mean is subtracted — DC removed once for the whole record,
which is cheaper than per-segment detrending and identical for a static sensor), averaged
over all segments of the record (mean). The amplitude spectral density is ASD = √PSD (one-sided) in
g/√Hz; the *noise density* over a band is :mod:`benchctl.analysis.spectrum.density`. The
frequency axis comes from the sample rate passed in — for bench runs the MCU frame rate measured
from its counters. A segment longer than the record is clipped to it (one segment), and
:meth:`Psd.segment_note` says so.

Large records: the record is processed in groups of whole Welch segments, each group read and
converted to float64 on its own, and the per-group means are combined with segment-count weights;
the result equals one ``scipy.signal.welch(y - mean(y), detrend=False)`` call over the whole
record (to rounding).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import welch

from benchctl.analysis._base import DEFAULT_CHUNK, Result, SampleSource, source_mean


@dataclass(frozen=True)
class Psd(Result):
    """One-sided Welch PSD: ``freq_hz`` (Hz), ``psd_g2_hz`` (g²/Hz); segment bookkeeping
    (``requested_nperseg``: the segment asked for, when longer than the record)."""

    freq_hz: np.ndarray
    psd_g2_hz: np.ndarray
    fs_hz: float
    nperseg: int
    noverlap: int
    n_segments: int
    window: str = "hann"
    detrend: str = "record mean"
    requested_nperseg: int | None = None

    @property
    def resolution_hz(self) -> float:
        """Bin spacing fs / nperseg (Hz)."""
        return self.fs_hz / self.nperseg

    def segment_note(self) -> str | None:
        """One sentence when the requested segment was longer than the record (else None)."""
        if self.requested_nperseg is None or self.requested_nperseg <= self.nperseg:
            return None
        return (f"nperseg {self.requested_nperseg} exceeds the record ({self.nperseg} samples):"
                f" the PSD is one segment of {self.nperseg} samples ({self.resolution_hz:.4g} Hz "
                "bins), which weights the middle of the record most (Hann window)")

    def asd_ug_rthz(self) -> np.ndarray:
        """One-sided amplitude spectral density √PSD in µg/√Hz."""
        return np.sqrt(self.psd_g2_hz) * 1e6


def welch_psd(
    source: SampleSource,
    fs_hz: float,
    *,
    scale: float = 1.0,
    nperseg: int = 16384,
    overlap: float = 0.5,
    chunk: int = DEFAULT_CHUNK,
    mean: float | None = None,
) -> Psd:
    """Welch PSD of ``source`` (× ``scale`` → g) at ``fs_hz``; see the module conventions.

    ``nperseg`` is clipped to the record length (``Psd.requested_nperseg`` keeps the request);
    ``overlap`` is a fraction in [0, 1). ``mean``: the record's mean in its own units, when
    the caller has it (``source_mean(source, chunk)``: one pass over the record saved).
    """
    n = len(source)
    if n < 8:
        raise ValueError(f"record too short for a PSD: {n} samples")
    if not 0.0 <= overlap < 1.0:
        raise ValueError(f"overlap must be in [0, 1), got {overlap!r}")
    requested = int(nperseg)
    nperseg = int(min(nperseg, n))
    noverlap = round(overlap * nperseg)
    noverlap = min(noverlap, nperseg - 1)
    step = nperseg - noverlap
    n_seg = (n - noverlap) // step
    group = max(1, (chunk - noverlap) // step)
    if mean is None:
        mean = source_mean(source, chunk)
    acc = np.zeros(nperseg // 2 + 1)
    freq = np.zeros(0)
    for k0 in range(0, n_seg, group):
        k1 = min(n_seg, k0 + group)
        a = k0 * step
        b = (k1 - 1) * step + nperseg
        block = np.array(source[a:b], dtype=np.float64, copy=True)  # never touch the input
        block -= mean
        if scale != 1.0:
            block *= scale
        freq, p = welch(
            block, fs=fs_hz, window="hann", nperseg=nperseg, noverlap=noverlap,
            detrend=False, scaling="density", return_onesided=True, average="mean",
        )
        acc += p * (k1 - k0)
    return Psd(
        freq_hz=freq,
        psd_g2_hz=acc / n_seg,
        fs_hz=float(fs_hz),
        nperseg=nperseg,
        noverlap=noverlap,
        n_segments=n_seg,
        requested_nperseg=requested if requested > nperseg else None,
    )
