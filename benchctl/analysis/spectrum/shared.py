"""The Welch PSDs of one record, each segment length computed once (:class:`RecordSpectra`).

An analysis asks one record for PSDs at several resolutions: the analysis PSD
(``AnalysisSettings.nperseg``: noise density, lines), the comb PSD (a segment chosen so the
smallest comb spacing spans enough bins, :func:`benchctl.analysis.comb.psd.comb_nperseg`) and,
when the comb's fundamental is unresolved, a finer one. Each distinct segment length is
computed once and handed to every consumer (the same :class:`~benchctl.analysis.spectrum.
welch.Psd` object), and the record's mean (the Welch detrend) is computed once for all of
them. The numbers are those of :func:`~benchctl.analysis.spectrum.welch.welch_psd` called on
its own: the same function with the same inputs.
"""

from __future__ import annotations

from benchctl.analysis._base import DEFAULT_CHUNK, SampleSource, source_mean
from benchctl.analysis.spectrum.welch import Psd, welch_psd


class RecordSpectra:
    """Welch PSDs of ``source`` (× ``scale`` → g) at ``fs_hz`` Hz with ``overlap`` (fraction)
    and blocks of ``chunk`` samples, one per requested segment length (samples)."""

    def __init__(self, source: SampleSource, fs_hz: float, *, scale: float = 1.0,
                 overlap: float = 0.5, chunk: int = DEFAULT_CHUNK) -> None:
        self.source = source
        self.fs_hz = float(fs_hz)
        self.scale = scale
        self.overlap = overlap
        self.chunk = chunk
        self._mean: float | None = None
        self._psds: dict[int, Psd] = {}

    def __len__(self) -> int:
        return len(self.source)

    @property
    def computed(self) -> tuple[int, ...]:
        """The segment lengths computed so far (requested, samples), in order."""
        return tuple(self._psds)

    def psd(self, nperseg: int) -> Psd:
        """The PSD with segments of ``nperseg`` samples (clipped to the record as
        :func:`welch_psd` does; keyed by the request, so ``requested_nperseg`` is kept)."""
        key = int(nperseg)
        if key not in self._psds:
            if self._mean is None and len(self.source) >= 8:
                self._mean = source_mean(self.source, self.chunk)
            self._psds[key] = welch_psd(self.source, self.fs_hz, scale=self.scale, nperseg=key,
                                        overlap=self.overlap, chunk=self.chunk, mean=self._mean)
        return self._psds[key]
