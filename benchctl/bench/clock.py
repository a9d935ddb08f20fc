"""The host's clock: wall-clock stamps written to journals, lock files and run files, and the
frame rate of a stream timed by the host (independent of the MCU's crystal).

* :func:`host_frame_rate`: a stream's frame rate from the host's read times (time.monotonic(),
  s) and the payload byte count after each read, with a bound on its relative error (the
  spread of the reads around a straight line over the duration, plus the host clock's own
  tolerance :data:`HOST_CLOCK_TOLERANCE`).
* :func:`compare_clocks`: that rate against a reference (the MCU's END counters: a check of
  the MCU clock; or the profile's prediction: a run on the HSI), no check when the host did not
  see the stream in real time.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

import numpy as np


def utc_now_iso() -> str:
    """The current UTC time as ``yyyy-mm-ddThh:mm:ss.mmmZ``."""
    return datetime.now(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


class _Jsonable:
    """``to_dict()`` of a dataclass of plain floats, ints, strings and nested ones."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)  # type: ignore[call-overload, no-any-return]


#: Relative error allowed for the host's own clock (a PC crystal, or NTP-disciplined: better).
HOST_CLOCK_TOLERANCE = 1e-4
#: A host rate further than this (relative) from the reference: the host did not see the
#: stream in real time (a bench in virtual time, or output buffered far ahead of the line).
REALTIME_LIMIT = 0.10
#: Shortest stream (host s) and fewest reads that time a stream.
MIN_HOST_DURATION_S = 0.5
MIN_HOST_CHUNKS = 5


@dataclass(frozen=True)
class HostRate(_Jsonable):
    """A stream's frame rate by the host's clock. ``frame_rate_hz`` frames/s from a straight
    line through (payload bytes, read time) of every read; ``bound_rel`` bounds its relative
    error: the spread of the reads around the line (transport latency, adapter buffering: a
    read is late, never early) over the duration, plus :data:`HOST_CLOCK_TOLERANCE`.
    ``observable`` False: ``reason`` says why (too short, too few reads)."""

    observable: bool
    reason: str
    frame_rate_hz: float | None
    bound_rel: float | None
    duration_s: float
    n_chunks: int
    frames: float = 0.0  # frames received between the first and the last read


def host_frame_rate(
    chunk_times_s: Sequence[float] | np.ndarray,
    chunk_end_offsets: Sequence[int] | np.ndarray,
    frame_bytes: int,
) -> HostRate:
    """Frame rate (frames/s) of a stream from the host's read times (s, any origin) and the
    payload byte count after each read; ``frame_bytes`` per frame (3 paper, 5 checked). Reads
    that brought no payload are left out, and so is the last read: it also carries the END
    line and returns only once the line has gone quiet, late for its bytes."""
    t = np.asarray(chunk_times_s, dtype=float)[:-1]
    b = np.asarray(chunk_end_offsets, dtype=float)[:-1]
    keep = np.concatenate([[True], np.diff(b) > 0]) if b.size else np.zeros(0, bool)
    t, b = t[keep], b[keep]
    duration = float(t[-1] - t[0]) if t.size else 0.0
    frames = float(b[-1] - b[0]) / frame_bytes if t.size else 0.0
    if t.size < MIN_HOST_CHUNKS or duration < MIN_HOST_DURATION_S or frames <= 0:
        return HostRate(False, f"{t.size} reads over {duration:.3f} s (need >= "
                        f"{MIN_HOST_CHUNKS} over >= {MIN_HOST_DURATION_S:g} s)",
                        None, None, duration, int(t.size), frames)
    slope, icept = np.polyfit(b, t, 1)  # s per byte
    resid = t - (slope * b + icept)
    spread = float(resid.max() - resid.min())
    return HostRate(True, "ok", 1.0 / (float(slope) * frame_bytes),
                    spread / duration + HOST_CLOCK_TOLERANCE, duration, int(t.size), frames)


@dataclass(frozen=True)
class ClockComparison(_Jsonable):
    """The host's frame rate against a reference rate (the MCU's END counters, or the profile's
    prediction). ``difference`` = host / reference − 1 (for the MCU's counters: how much the
    MCU clock runs fast against the host's), ``bound`` its error bound (host bound plus the
    reference's own), ``disagree`` when ``|difference|`` exceeds ``bound + tolerance``.
    ``checked`` False: ``reason`` says why (not observable, not in real time)."""

    checked: bool
    reason: str
    host: HostRate
    reference_hz: float
    difference: float | None
    bound: float | None
    disagree: bool


def compare_clocks(
    host: HostRate, reference_hz: float, reference_bound: float = 0.0, tolerance: float = 0.0
) -> ClockComparison:
    """Compare ``host`` with ``reference_hz`` (frames/s; its relative error bound
    ``reference_bound``); ``tolerance`` (relative) is allowed on top of both bounds. A stream
    that reached the host much faster (or slower) than the reference rate says the host does
    not see it in real time: no check then."""
    expected_s = host.frames / reference_hz
    if host.frames > 0 and host.duration_s > 0:
        speed = expected_s / host.duration_s
        if abs(speed - 1.0) > REALTIME_LIMIT:
            return ClockComparison(False, f"the host did not see the stream in real time (it "
                                   f"arrived at {speed:.3g}x the reference rate: a bench in "
                                   "virtual time or buffered output)", host, reference_hz,
                                   None, None, False)
    if not host.observable or host.frame_rate_hz is None or host.bound_rel is None:
        return ClockComparison(False, f"host timing not usable: {host.reason}", host,
                               reference_hz, None, None, False)
    d = host.frame_rate_hz / reference_hz - 1.0
    bound = host.bound_rel + reference_bound
    return ClockComparison(True, "ok", host, reference_hz, d, bound,
                           abs(d) > bound + tolerance)
