"""Repeat counts: runs of identical consecutive samples and the bench's effective update rate.

Definitions (samples are integer LSB; torn samples, see :mod:`benchctl.analysis.beat.torn`, are
replaced by the previous untorn sample first so a torn spike does not split a run):

* *run*: a maximal sequence of identical consecutive samples. The first and the last run of a
  record are truncated by the record and are left out of the distribution.
* *typical run length* ``L*``: the most frequent run length (ties: the shorter). When reads
  oversample the sensor by P = f_read/f_update frames per update, a run that holds one update
  lasts ⌊P⌋ or ⌈P⌉ frames; two equal consecutive updates merge into one run of ≈2P, etc.
* *dominant single-update cluster*: runs with length in ``[L*-1, L*+1]`` — merged runs (≥ 2P-1)
  and torn fragments fall outside it as long as P ≥ 2.
* **repeat count** (the bench's "repeats", an integer): ``L*``.
* **mean repeats**: the mean run length inside the cluster (≈ P, not biased by merges).
* overall mean run length: frames / runs (biased up by merged runs; for reference only).

Effective update rate (the bench's published formula):
``f_update = received payload bits/s ÷ (24 × repeats)``, with received payload bits/s from the
MCU counters ``24 × FRAMES × TICKHZ / TICKS`` (exact) or from host chunk arrival times.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from benchctl.analysis._base import DEFAULT_CHUNK, Result, SampleSource
from benchctl.analysis.beat.torn import masked_window, repair
from benchctl.bench.timing import PAYLOAD_BITS_PER_FRAME


def change_indices(
    source: SampleSource,
    chunk: int = DEFAULT_CHUNK,
    max_keep: int | None = None,
    torn_idx: np.ndarray | None = None,
) -> tuple[np.ndarray, int, tuple[np.ndarray, np.ndarray]]:
    """Change indices (first sample of every run after the first) and the run-length histogram.

    Returns ``(indices, total changes, (lengths, counts))``. ``indices`` holds every change, or
    every s-th one (s = ⌈len/max_keep⌉) when ``max_keep`` is given and the record is long; the
    histogram always counts every complete run. Torn samples are repaired first
    (``torn_idx``: precomputed :func:`benchctl.analysis.beat.torn.torn_indices`).
    """
    n = len(source)
    stride = 1 if max_keep is None or n <= max_keep else -(-n // max_keep)
    out: list[np.ndarray] = []
    hist: dict[int, int] = {}
    total = 0
    last: int | None = None
    for a in range(0, n, chunk):
        lo = max(0, a - 64)
        end = min(a + chunk, n)
        raw, mask = masked_window(source, lo, end, torn_idx)
        block = repair(raw, mask)
        j0 = max(a, 1)
        cur = block[j0 - lo : end - lo]
        prev = block[j0 - 1 - lo : end - 1 - lo]
        ch = np.flatnonzero(cur != prev) + j0
        if ch.size:
            lengths = np.diff(ch) if last is None else np.diff(np.concatenate(([last], ch)))
            vals, cnts = np.unique(lengths, return_counts=True)
            for v, c in zip(vals.tolist(), cnts.tolist(), strict=True):
                hist[v] = hist.get(v, 0) + c
            last = int(ch[-1])
        out.append(ch[(np.arange(total, total + ch.size) % stride) == 0] if stride > 1 else ch)
        total += ch.size
    keys = np.array(sorted(hist), dtype=np.int64)
    counts = np.array([hist[k] for k in keys.tolist()], dtype=np.int64)
    idx = np.concatenate(out) if out else np.zeros(0, dtype=np.int64)
    return idx, total, (keys, counts)


@dataclass(frozen=True)
class RepeatStats(Result):
    """Run-length statistics (all lengths in frames = samples).

    ``lengths``/``counts``: distribution of complete runs; ``repeat_count`` = ``L*`` (mode);
    ``mean_repeats`` = mean inside the cluster ``[L*-1, L*+1]``; ``cluster_fraction`` = share of
    runs in it; ``mean_run_length`` = overall mean (merged runs included).
    """

    n_samples: int
    n_runs: int
    lengths: np.ndarray
    counts: np.ndarray
    repeat_count: int | None
    mean_repeats: float | None
    cluster_fraction: float | None
    mean_run_length: float | None

    @property
    def mean_repeats_stderr(self) -> float | None:
        """Standard error of ``mean_repeats`` (frames): the spread of the run lengths inside the
        cluster / √(runs in it), as if the runs were independent draws. None without a cluster
        of at least 2 runs."""
        if self.repeat_count is None or self.mean_repeats is None:
            return None
        in_cl = (self.lengths >= self.repeat_count - 1) & (self.lengths <= self.repeat_count + 1)
        n = int(self.counts[in_cl].sum())
        if n < 2:
            return None
        dev = self.lengths[in_cl] - self.mean_repeats
        var = float((self.counts[in_cl] * dev * dev).sum()) / (n - 1)
        return (var / n) ** 0.5


def repeat_stats_from_histogram(
    lengths: np.ndarray, counts: np.ndarray, n_samples: int
) -> RepeatStats:
    """:class:`RepeatStats` from a run-length histogram of a record of ``n_samples``."""
    if lengths.size == 0:
        return RepeatStats(n_samples, 0, lengths, counts, None, None, None, None)
    mode = int(lengths[int(np.argmax(counts))])  # argmax takes the first (shorter) on ties
    in_cl = (lengths >= mode - 1) & (lengths <= mode + 1)
    cl_n = int(counts[in_cl].sum())
    mean_cl = float((lengths[in_cl] * counts[in_cl]).sum() / cl_n)
    n_runs = int(counts.sum())
    return RepeatStats(
        n_samples=n_samples,
        n_runs=n_runs,
        lengths=lengths,
        counts=counts,
        repeat_count=mode,
        mean_repeats=mean_cl,
        cluster_fraction=cl_n / n_runs,
        mean_run_length=float((lengths * counts).sum() / n_runs),
    )


def repeat_stats(source: SampleSource, chunk: int = DEFAULT_CHUNK) -> RepeatStats:
    """Run-length statistics of integer LSB samples (definitions in the module docstring)."""
    _, _, (lengths, counts) = change_indices(source, chunk, max_keep=1)
    return repeat_stats_from_histogram(lengths, counts, len(source))


def mcu_payload_bits_per_s(frames: int, ticks: int, tick_hz: float) -> float:
    """Received payload bits/s from the MCU counters: ``24 × FRAMES × TICKHZ / TICKS``."""
    if ticks <= 0:
        raise ValueError(f"TICKS must be positive, got {ticks!r}")
    return PAYLOAD_BITS_PER_FRAME * frames * tick_hz / ticks


def host_payload_bits_per_s(chunk_times_s: Sequence[float], chunk_frames: Sequence[int]) -> float:
    """Received payload bits/s from host chunk arrival times (s) and frames per chunk.

    Frames that arrived after the first chunk divided by the time from the first to the last
    chunk: ``24 × Σ_{k≥1} frames_k / (t_last - t_first)``.
    """
    t = np.asarray(chunk_times_s, dtype=float)
    f = np.asarray(chunk_frames, dtype=float)
    if t.size < 2 or t[-1] <= t[0]:
        raise ValueError("need at least two chunks with increasing arrival times")
    return PAYLOAD_BITS_PER_FRAME * float(f[1:].sum()) / float(t[-1] - t[0])


def effective_update_rate_hz(payload_bits_per_s: float, repeats: float) -> float:
    """The bench's formula: ``payload bits/s ÷ (24 × repeats)`` (Hz)."""
    return payload_bits_per_s / (PAYLOAD_BITS_PER_FRAME * repeats)
