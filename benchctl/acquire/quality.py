"""Is a captured stream the device's data? Thresholds a complete run must meet.

The paper's 3-byte frame (``0xCC``, DATAx0, DATAx1) carries no checksum, so what the host can
check is the frame *count* and the *sync*: the device's END line says how many frames it sent
(``END FRAMES=n``); the decoder says how many it decoded, how often it lost the frame phase and
how many bytes it skipped (:class:`benchctl.bench.protocol.DecoderStats`). The checked frame
(``0xCC, SEQ, DATAx0, DATAx1, CRC``) adds CRC errors and SEQ gaps
(:class:`benchctl.bench.checked.CheckedStats`). A measured stream that misses these thresholds
is not stored as complete: the attempt fails (retryable) with an error naming the numbers, and
is retried (docs/automation.md, *Data quality*).

- decoded frames within :data:`MIN_DECODED_FRACTION` .. ``2 - MIN_DECODED_FRACTION`` of the
  END count (at most 0.1 % lost, and no more than 0.1 % extra frames made of junk);
- sync losses at most :data:`MAX_SYNC_LOSSES_PER_MILLION` per 10^6 END frames (at least 1);
- discarded bytes at most :data:`MAX_DISCARDED_FRACTION` of the payload bytes received
  (at least :data:`MIN_DISCARDED_ALLOWANCE` bytes);
- checked format only: CRC errors at most :data:`MAX_CRC_ERRORS_PER_MILLION` per 10^6 END
  frames (rounded down: below 10^5 frames none is allowed), and frames missing by SEQ
  (``lost_frames``) at most ``1 - MIN_DECODED_FRACTION`` of the END count.

:func:`check_host_rate` is the extra check of a run whose MCU reports ``STAT? CLK=HSI``: its
own counters run on the same wrong clock, so the frame rate is timed by the host instead and
must agree with the prediction within its bound plus :data:`HSI_RATE_TOLERANCE`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from benchctl.bench.checked import CheckedStats
from benchctl.bench.clock import compare_clocks, host_frame_rate
from benchctl.bench.protocol import DecoderStats, EndLine

#: Decoded frames / END FRAMES must be at least this (and at most 2 minus this).
MIN_DECODED_FRACTION = 0.999
#: Sync losses allowed per 10^6 frames the device sent (1 %).
MAX_SYNC_LOSSES_PER_MILLION = 10_000
#: Discarded bytes allowed as a fraction of the payload bytes received (5 %).
MAX_DISCARDED_FRACTION = 0.05
#: Discarded bytes always allowed (a short stream's single resync), bytes.
MIN_DISCARDED_ALLOWANCE = 64
#: Checked format: frames rejected for a wrong CRC allowed per 10^6 frames sent (10 ppm).
MAX_CRC_ERRORS_PER_MILLION = 10


#: A run on the HSI fails when the host-timed frame rate differs from the prediction by more
#: than this (relative) beyond the host timing's bound (0.1 %, calibrate's default tolerance).
HSI_RATE_TOLERANCE = 1e-3


class StreamQualityError(Exception):
    """The measured stream missed a threshold (retryable: a new attempt may be clean)."""


def check_stream(stats: DecoderStats, end: EndLine) -> str | None:
    """Why the decoded stream is not the device's data (None: it meets every threshold)."""
    sent = end.frames
    got = stats.frames
    problems: list[str] = []
    lo = MIN_DECODED_FRACTION * sent
    hi = (2.0 - MIN_DECODED_FRACTION) * sent
    if got < lo or got > hi:
        pct = 100.0 * got / sent if sent else 0.0
        problems.append(f"decoded {got} frames of the {sent} the device sent ({pct:.2f} %, "
                        f"allowed >= {100 * MIN_DECODED_FRACTION:g} %)"
                        if got < lo else
                        f"decoded {got} frames but the device sent {sent} (junk decoded as "
                        f"frames; allowed <= {100 * (2 - MIN_DECODED_FRACTION):g} %)")
    max_losses = max(1, MAX_SYNC_LOSSES_PER_MILLION * sent // 1_000_000)
    if stats.sync_losses > max_losses:
        problems.append(f"{stats.sync_losses} sync losses (allowed <= {max_losses}: "
                        f"{MAX_SYNC_LOSSES_PER_MILLION} per 10^6 frames)")
    max_disc = max(MIN_DISCARDED_ALLOWANCE, int(MAX_DISCARDED_FRACTION * stats.bytes_in))
    if stats.discarded_bytes > max_disc:
        problems.append(f"{stats.discarded_bytes} of {stats.bytes_in} bytes discarded "
                        f"(allowed <= {max_disc}: {100 * MAX_DISCARDED_FRACTION:g} %)")
    if isinstance(stats, CheckedStats):
        max_crc = MAX_CRC_ERRORS_PER_MILLION * sent // 1_000_000
        if stats.crc_errors > max_crc:
            problems.append(f"{stats.crc_errors} frames with a wrong CRC (allowed <= {max_crc}: "
                            f"{MAX_CRC_ERRORS_PER_MILLION} per 10^6 frames)")
        max_lost = int((1.0 - MIN_DECODED_FRACTION) * sent)
        if stats.lost_frames > max_lost:
            problems.append(f"{stats.lost_frames} frames missing by SEQ in {stats.seq_gaps} "
                            f"gaps (allowed <= {max_lost}: "
                            f"{100 * (1 - MIN_DECODED_FRACTION):.1f} %)")
    if not problems:
        return None
    return "stream failed the data-quality check: " + "; ".join(problems)


def check_host_rate(
    predicted_hz: float,
    chunk_times_s: Sequence[float] | np.ndarray,
    chunk_end_offsets: Sequence[int] | np.ndarray,
    frame_bytes: int,
) -> tuple[str | None, str]:
    """(why the stream fails, what was found) for a stream of an MCU on its HSI: the frame
    rate by the host's read times (:func:`benchctl.bench.clock.host_frame_rate`)
    against ``predicted_hz`` (frames/s). Fails when they differ by more than the host bound
    plus :data:`HSI_RATE_TOLERANCE`; a stream the host cannot time (too short, not seen in real
    time) passes with the reason in the note."""
    cmp = compare_clocks(host_frame_rate(chunk_times_s, chunk_end_offsets, frame_bytes),
                         predicted_hz, tolerance=HSI_RATE_TOLERANCE)
    if not cmp.checked or cmp.difference is None or cmp.bound is None:
        return None, f"CLK=HSI: frame rate not checked against the host clock ({cmp.reason})"
    host = cmp.host.frame_rate_hz
    found = (f"CLK=HSI: host-timed frame rate {host:.2f} frames/s, {cmp.difference * 100:+.3f} % "
             f"(bound ±{cmp.bound * 100:.3f} %) from the predicted {predicted_hz:.2f}")
    if not cmp.disagree:
        return None, found
    return (f"stream failed the clock check: {found}, more than the tolerance "
            f"{HSI_RATE_TOLERANCE * 100:g} % beyond the bound: the MCU's HSI is off and every "
            "rate of this run with it (fix the HSE/crystal, or calibrate on the HSI)"), found
