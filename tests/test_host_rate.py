"""A host-clock rate that disagrees with the MCU counters (virtual-time bench, a host that
buffered the stream) is not printed as a measurement (issue 10)."""

from __future__ import annotations

import numpy as np

from benchctl.analysis import analyze_run
from benchctl.report.compute.outcome import HOST_RATE_TOLERANCE, from_run_analysis


def _outcome(host_duration_s: float):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(0)
    n, fs = 20_000, 3000.0
    s = np.repeat(rng.integers(-3, 4, n // 2), 2).astype(np.int16)
    chunks = np.full(20, n // 20)  # frames per chunk
    times = np.linspace(host_duration_s / 20, host_duration_s, 20)
    ra = analyze_run(s, lsb_per_g=256.0, frames=n, ticks=round(n / fs * 1e6), tick_hz=1e6,
                     host_chunk_times_s=times, host_chunk_frames=chunks)
    return from_run_analysis(ra)


def test_consistent_host_rate_is_kept() -> None:
    out = _outcome(20_000 / 3000.0)
    assert out.metrics["payload_rate_host"] is not None
    assert abs(out.metrics["payload_rate_host"] / out.metrics["payload_rate"] - 1) < 0.06


def test_virtual_time_host_rate_is_dropped_with_a_note() -> None:
    out = _outcome(0.001)  # the whole stream "arrived" in 1 ms of host time
    assert out.metrics["payload_rate_host"] is None
    assert any("host clock did not follow the stream" in n for n in out.notes)
    assert HOST_RATE_TOLERANCE == 0.05
