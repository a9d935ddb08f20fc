"""One run: configure -> verify -> settle stream (discarded) -> measured stream -> STAT?.

:func:`capture_run` never raises for device-side problems: the returned :class:`RunRecord`
has ``status`` ``complete``, ``failed`` (``error`` says why; whatever arrived is kept) or
``aborted`` (``should_stop`` returned True: the stream was stopped, what arrived is kept).
A measured stream that misses the data-quality thresholds of :mod:`benchctl.acquire.quality`
(decoded frames vs the device's END count, sync losses, discarded bytes; CRC errors and SEQ
gaps in the checked frame format) is ``failed`` (retryable), its error naming the numbers.
The stream is decoded in the run's frame format (``spec.frame_format``).
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime

import numpy as np
import serial

from benchctl.acquire.quality import StreamQualityError, check_host_rate, check_stream
from benchctl.bench import timing
from benchctl.bench.config import BenchConfig
from benchctl.bench.device import ConfigMismatch, Device, ReadBack
from benchctl.bench.frames import Decoder, decode, new_decoder
from benchctl.bench.protocol import DecoderStats, EndLine, Identity
from benchctl.bench.session import (
    DeviceError,
    DeviceInterrupted,
    DeviceReplyError,
    DeviceTimeout,
)
from benchctl.bench.streaming import StreamProgress, StreamResult, frames_for_duration
from benchctl.campaign.spec import RunSpec
from benchctl.errors import UserError

PROGRESS_INTERVAL_S = 0.2
STATUSES = ("complete", "failed", "aborted")


class SampleSink:
    """Growing int16 buffer (amortised doubling from an expected size): the decoded samples
    of a stream are held once, not as a list of blocks plus their concatenation."""

    def __init__(self, expected: int) -> None:
        self._buf = np.empty(max(1024, expected), dtype=np.int16)
        self.size = 0

    def append(self, block: np.ndarray) -> None:
        end = self.size + block.size
        if end > self._buf.size:
            grown = np.empty(max(end, 2 * self._buf.size), dtype=np.int16)
            grown[: self.size] = self._buf[: self.size]
            self._buf = grown
        self._buf[self.size : end] = block
        self.size = end

    def array(self) -> np.ndarray:
        """The samples (a view when the buffer is exactly full, else a trimmed copy)."""
        if self.size == self._buf.size:
            return self._buf
        out = self._buf[: self.size].copy()
        self._buf = np.empty(0, dtype=np.int16)
        return out


@dataclass
class CaptureProgress:
    """Progress of the measured stream (settle stream: ``phase == "settle"``)."""

    frames: int  # frames decoded so far
    frames_total: int  # frames requested
    bytes_per_s: float  # payload bytes received / wall time since STREAM, B/s
    sync_losses: int  # count of decoder sync losses so far
    phase: str = "measure"  # "settle" or "measure"
    elapsed_s: float = 0.0  # wall time since this stream's STREAM command, s


@dataclass
class RunRecord:
    """Everything one run produced (input of :func:`benchctl.acquire.store.write_run`).

    Rates: ``mcu_frame_rate_hz`` = END FRAMES x TICKHZ / TICKS (frames/s, exact MCU rate);
    ``payload_bits_per_s`` = 24 x that (bit/s, the paper's convention in both frame formats);
    ``decoder`` is a :class:`benchctl.bench.checked.CheckedStats` in the checked format.
    Times: UTC datetimes; ``chunk_times_s`` are time.monotonic() offsets (s) from the STREAM
    command, ``chunk_end_offsets`` the payload byte count at each chunk.
    """

    spec: RunSpec
    status: str = "failed"
    error: str | None = None
    error_type: str | None = None  # exception class name, e.g. "DeviceTimeout"
    #: False when retrying the same spec cannot help (the device refused a setting with
    #: ERR 101/102, or the read-back contradicts the spec); True for link/timeouts/faults.
    retryable: bool = True
    raw: bytes | bytearray = b""
    samples: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int16))
    decoder: DecoderStats = field(default_factory=DecoderStats)
    identity: Identity | None = None
    readback: ReadBack | None = None
    stat_before: dict[str, str] = field(default_factory=dict)
    stat_after: dict[str, str] = field(default_factory=dict)
    end: EndLine | None = None
    frames_requested: int = 0
    settle_frames_requested: int = 0
    settle_bytes: int = 0
    settle_end: EndLine | None = None
    prediction: timing.Prediction | None = None
    chunk_times_s: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.float64))
    chunk_end_offsets: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    stream_start_utc: datetime | None = None
    start_utc: datetime = field(default_factory=lambda: datetime.now(UTC))
    end_utc: datetime | None = None

    @property
    def counters_consistent(self) -> bool | None:
        """END FRAMES equals the STAT? FRAMES difference across the stream (None: unknown).
        False flags a damaged END line (e.g. a flipped digit) or a device reset."""
        try:
            delta = int(self.stat_after["FRAMES"]) - int(self.stat_before["FRAMES"])
        except (KeyError, ValueError):
            return None
        return None if self.end is None else delta == self.end.frames

    @property
    def mcu_frame_rate_hz(self) -> float | None:
        return None if self.end is None else self.end.frame_rate_hz

    @property
    def payload_bits_per_s(self) -> float | None:
        return None if self.end is None else self.end.payload_bits_per_s


def capture_run(
    device: Device,
    spec: RunSpec,
    bench: BenchConfig,
    *,
    progress: Callable[[CaptureProgress], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> RunRecord:
    """Run one acquisition on ``device`` and return its record (see module docstring)."""
    profile = bench.profile
    record = RunRecord(spec=spec)
    try:
        record.prediction = timing.predict(
            profile, spec.odr_hz, spec.usart_baud, spec.spi_hz, spec.read_mode, spec.pacing,
            spec.frame_format,
        )
    except ValueError as exc:
        return _finish(record, "failed", exc)
    rate = record.prediction.frame_rate_hz
    cap = spec.capture
    record.frames_requested = (
        cap.frames if cap.frames is not None else frames_for_duration(cap.duration_s or 0.0, rate)
    )
    record.settle_frames_requested = math.ceil(cap.settle_s * rate) if cap.settle_s > 0 else 0
    expected_s = (record.frames_requested + record.settle_frames_requested) / rate
    run_timeout = cap.timeout_s if cap.timeout_s is not None else 2.0 * expected_s + 10.0
    t_run = time.monotonic()
    default_baud = profile.mcu.default_baud
    device.should_stop = should_stop  # every reply wait sees a signal at once
    try:
        try:
            device.sync()
        except DeviceError:
            device.recover_baud([default_baud, round(record.prediction.achieved_baud)])
        record.identity = device.identify()
        record.readback = device.configure(spec, profile)
        if should_stop is not None and should_stop():
            return _finish(record, "aborted", None)
        if record.settle_frames_requested:
            settle = device.stream(
                record.settle_frames_requested,
                should_stop=should_stop,
                deadline_s=_remaining(run_timeout, t_run),
                on_chunk=_progress_cb(progress, record.settle_frames_requested, "settle",
                                      frame_bytes=record.prediction.frame_bytes),
            )
            record.settle_bytes = len(settle.raw)
            record.settle_end = settle.end
            if settle.stopped:
                return _finish(record, "aborted", None)
        record.stat_before = device.stat()
        decoder = new_decoder(spec.frame_format)
        parts = SampleSink(record.frames_requested)
        cb = _progress_cb(progress, record.frames_requested, "measure", decoder, parts)
        try:
            result = device.stream(
                record.frames_requested,
                should_stop=should_stop,
                deadline_s=_remaining(run_timeout, t_run),
                on_chunk=cb,
            )
        except DeviceTimeout as exc:
            _keep_partial(record, exc.raw, spec.frame_format)
            raise
        _keep_stream(record, result, decoder, parts)
        record.stat_after = device.stat()
        status = "aborted" if result.stopped else "complete"
        if result.end.status == "ERROR":
            error = DeviceError("device ended the stream with STATUS=ERROR")
            return _finish(record, "failed", error)
        why = None if result.stopped else check_stream(record.decoder, result.end)
        rb, pred = record.readback, record.prediction
        if why is None and not result.stopped and rb is not None and rb.on_hsi and pred:
            why, found = check_host_rate(pred.frame_rate_hz, result.chunk_times_s,
                                         result.chunk_end_offsets, pred.frame_bytes)
            rb.notes.append(found)  # the run file says what the host clock showed
        if why is not None:  # not the device's data: a failed (retryable) attempt
            return _finish(record, "failed", StreamQualityError(why))
        return _finish(record, status, None)
    except DeviceInterrupted:  # should_stop while waiting for a reply
        return _finish(record, "aborted", None)
    except (UserError, serial.SerialException, OSError) as exc:
        return _finish(record, "failed", exc)
    finally:
        device.should_stop = None  # restoring the baud is not cut short …
        stopping = should_stop is not None and should_stop()
        if not (stopping and record.identity is None):  # … unless the device never answered
            _restore_default_baud(device, default_baud, stop_first=record.status == "failed")


def _remaining(run_timeout: float, t_run: float) -> float:
    return max(0.1, run_timeout - (time.monotonic() - t_run))


def _progress_cb(
    progress: Callable[[CaptureProgress], None] | None,
    total: int,
    phase: str,
    decoder: Decoder | None = None,
    parts: SampleSink | None = None,
    frame_bytes: int = 3,
) -> Callable[[StreamProgress], None] | None:
    """on_chunk callback: feeds the decoder (measure phase), reports every ~0.2 s (settle
    phase: frames counted as payload bytes / ``frame_bytes``)."""
    if progress is None and decoder is None:
        return None
    last = [-math.inf]

    def on_chunk(p: StreamProgress) -> None:
        if decoder is not None and parts is not None and p.data:
            samples = decoder.feed(p.data)
            if samples.size:
                parts.append(samples)
        if progress is None or p.elapsed_s - last[0] < PROGRESS_INTERVAL_S:
            return
        last[0] = p.elapsed_s
        frames = (decoder.stats.frames if decoder is not None
                  else p.payload_bytes // frame_bytes)
        progress(
            CaptureProgress(
                frames=frames,
                frames_total=total,
                bytes_per_s=p.payload_bytes / p.elapsed_s if p.elapsed_s > 0 else 0.0,
                sync_losses=decoder.stats.sync_losses if decoder is not None else 0,
                phase=phase,
                elapsed_s=p.elapsed_s,
            )
        )

    return on_chunk


def _keep_stream(
    record: RunRecord, result: StreamResult, decoder: Decoder, parts: SampleSink
) -> None:
    record.raw = result.raw
    record.decoder = decoder.finish()
    record.samples = parts.array()
    record.end = result.end
    record.chunk_times_s = result.chunk_times_s
    record.chunk_end_offsets = result.chunk_end_offsets
    record.stream_start_utc = result.start_utc


def _keep_partial(record: RunRecord, raw: bytes | bytearray, frame_format: str) -> None:
    """A stream that timed out: keep (and decode) whatever arrived."""
    record.raw = raw
    record.samples, record.decoder = decode(raw, frame_format)


def _finish(record: RunRecord, status: str, exc: BaseException | None) -> RunRecord:
    record.status = status
    if exc is not None:
        record.error = " ".join(str(exc).split()) or type(exc).__name__
        record.error_type = type(exc).__name__
        refused = isinstance(exc, DeviceReplyError) and exc.reply.code in (101, 102)
        record.retryable = not (refused or isinstance(exc, ConfigMismatch | ValueError))
    record.end_utc = datetime.now(UTC)
    return record


def _restore_default_baud(device: Device, default_baud: int, *, stop_first: bool) -> None:
    """Best effort: end any stream left running (after a failure) and leave the device at its
    default baud, so that the next run can talk to it."""
    try:
        if stop_first:
            with contextlib.suppress(DeviceError):
                device.stop()
        if int(device.ser.baudrate) != default_baud:
            device.set_baud(default_baud)
    except (UserError, serial.SerialException, OSError):
        pass
