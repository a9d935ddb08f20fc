"""Device client: the firmware command protocol over ANY pyserial object.

:class:`Device` wraps a ``serial.SerialBase`` (a real port, rfc2217, socket, or a URL handler)
and knows nothing about what is behind it. Every read is bounded: replies by ``timeout_s``,
streams by an overall deadline derived from their predicted duration.
"""

from __future__ import annotations

import contextlib
import math
import re
import time
from array import array
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime

import numpy as np
import serial

from benchctl import adxl346, timing
from benchctl.bench import Profile
from benchctl.errors import BenchUnavailable
from benchctl.protocol import (
    END_MARKER,
    EndLine,
    Identity,
    ProtocolError,
    Reply,
    encode_command,
    format_odr,
    parse_baud_reply,
    parse_end_line,
    parse_hex_byte,
    parse_identity,
    parse_kv,
    parse_reply,
)
from benchctl.spec import RunSpec

#: Longest wait of one pyserial read (s): bounds how late a deadline or should_stop is seen.
POLL_S = 0.05
#: Host wait after switching its own baud before sending (docs/protocol.md: >= 20 ms), s.
BAUD_SETTLE_S = 0.025
_MAX_READ = 1 << 20
#: Stream bytes held back from on_chunk until they cannot be part of the END line (or of a
#: busy line after it): an END line is <= 90 bytes, ERR 104 <= 64.
END_HOLD = 160
#: Bytes asked for per stream read when fewer are waiting (s. Device._read_some).
STREAM_READ = 1 << 14


class DeviceError(BenchUnavailable):
    """The device answered wrongly, not at all, or refused a command."""


class DeviceTimeout(DeviceError):
    """No (complete) answer within the deadline. ``raw`` holds the bytes received so far."""

    def __init__(self, message: str, raw: bytes = b"") -> None:
        super().__init__(message)
        self.raw = raw


class DeviceReplyError(DeviceError):
    """The device answered ``ERR <code> <text>``."""

    def __init__(self, command: str, reply: Reply) -> None:
        super().__init__(f"device refused {command!r}: {reply.line}")
        self.command = command
        self.reply = reply


class SensorMissing(DeviceError):
    """The board answers but its accelerometer does not (DEVID not 0xE5/0xE6, or ERR 105)."""


class ConfigMismatch(DeviceError):
    """The read-back after configuring does not match the run spec."""

    def __init__(self, message: str, readback: ReadBack) -> None:
        super().__init__(message)
        self.readback = readback


@dataclass(frozen=True)
class ReadBack:
    """Configuration as the device reports it after :meth:`Device.configure`.

    ``registers``: ADXL346 address -> byte read with ``REG?``; ``expected_registers``: what the
    spec implies; ``conf``: the ``CONF?`` fields; ``expected_conf``: what the spec implies
    (SPI and BAUD as achieved values); ``replies``: command -> OK payload of each setting;
    ``mismatches``: one text per difference (empty when verified).
    """

    registers: dict[int, int]
    expected_registers: dict[int, int]
    conf: dict[str, str]
    expected_conf: dict[str, str]
    replies: dict[str, str]
    achieved_baud: int
    brr: int
    achieved_spi_hz: float
    mismatches: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.mismatches


@dataclass
class StreamProgress:
    """Passed to ``on_chunk`` after every read: new payload bytes and totals so far."""

    data: bytes  # payload bytes newly confirmed (never part of the END line)
    payload_bytes: int  # payload bytes confirmed so far
    elapsed_s: float  # since the STREAM command was sent (time.monotonic), s


@dataclass
class StreamResult:
    """One stream: the payload bytes between ``OK STREAM n`` and ``END``, and timing.

    ``chunk_times_s``: time.monotonic() offset of each read that returned bytes, relative to
    ``start_monotonic`` (the moment the STREAM command was written), s. ``chunk_end_offsets``:
    payload byte count at each of those reads (bytes of the END line excluded; clamped).
    """

    requested_frames: int
    raw: bytes | bytearray
    end: EndLine
    start_utc: datetime
    start_monotonic: float
    end_utc: datetime
    chunk_times_s: np.ndarray
    chunk_end_offsets: np.ndarray
    stopped: bool = False  # the host sent STOP
    trailing_lines: list[str] = field(default_factory=list)  # e.g. ERR 104 after END
    garbled_end: bool = False  # the END line arrived damaged before "FRAMES=" (see stream())

    @property
    def wall_s(self) -> float:
        """Host wall-clock time from the STREAM command to the END line, s."""
        return (self.end_utc - self.start_utc).total_seconds()


class Device:
    """The firmware protocol on a pyserial object (real, rfc2217, socket, URL handler...).

    ``timeout_s`` bounds every reply; ``profile`` gives the default baud and the baud-switch
    confirm timeout (and is replaced by the one passed to :meth:`configure`).
    """

    def __init__(
        self, ser: serial.SerialBase, *, timeout_s: float = 1.0, profile: Profile | None = None
    ) -> None:
        self.ser = ser
        self.timeout_s = timeout_s
        self.profile = profile or Profile()
        self.identity: Identity | None = None
        self.frame_rate_hz: float | None = None  # predicted by the last configure()
        self._rx = bytearray()
        if ser.timeout is None or ser.timeout > POLL_S:
            ser.timeout = POLL_S

    # ------------------------------------------------------------------ low level

    def _write(self, data: bytes) -> None:
        try:
            self.ser.write(data)
            self.ser.flush()
        except (serial.SerialException, OSError) as exc:
            raise DeviceError(f"write to {self.ser.port} failed: {exc}") from exc

    def _read_some(self, want: int = 1) -> bytes:
        """One bounded read (<= POLL_S): everything waiting, or up to ``want`` bytes.

        Asking for more than is waiting makes a real port return when ``want`` bytes arrived
        or after its timeout (POLL_S), so a stream is read in <= ~20 chunks/s, not per byte.
        """
        try:
            waiting = self.ser.in_waiting
            return self.ser.read(min(max(1, waiting, want), _MAX_READ))
        except (serial.SerialException, OSError) as exc:
            raise DeviceError(f"read from {self.ser.port} failed: {exc}") from exc

    def _read_line(self, timeout_s: float | None = None) -> str:
        """Next line (CR LF stripped) within ``timeout_s``; raises DeviceTimeout."""
        deadline = time.monotonic() + (self.timeout_s if timeout_s is None else timeout_s)
        while True:
            nl = self._rx.find(b"\n")
            if nl >= 0:
                line = bytes(self._rx[:nl])
                del self._rx[: nl + 1]
                return line.rstrip(b"\r").decode("ascii", errors="replace")
            if time.monotonic() >= deadline:
                raw = bytes(self._rx)
                raise DeviceTimeout(
                    f"no reply line from {self.ser.port} within "
                    f"{self.timeout_s if timeout_s is None else timeout_s:g} s"
                    + (f" (got {raw[:40]!r})" if raw else ""),
                    raw,
                )
            self._rx += self._read_some()

    def _discard_input(self) -> None:
        self._rx.clear()
        try:
            self.ser.reset_input_buffer()
        except (serial.SerialException, OSError) as exc:
            raise DeviceError(f"reset of {self.ser.port} input failed: {exc}") from exc

    def command(self, command: str, *args: object, timeout_s: float | None = None) -> Reply:
        """Send one command, return its reply (OK or ERR). Raises DeviceTimeout/DeviceError."""
        self._write(encode_command(command, *args))
        line = self._read_line(timeout_s)
        try:
            return parse_reply(line)
        except ProtocolError as exc:
            raise DeviceError(f"{command}: {exc}") from exc

    def query(self, command: str, *args: object, timeout_s: float | None = None) -> str:
        """Send one command, return the OK payload; ERR raises DeviceReplyError/SensorMissing."""
        reply = self.command(command, *args, timeout_s=timeout_s)
        if not reply.ok:
            text = " ".join([command, *map(str, args)])
            if reply.code == 105:
                raise SensorMissing(f"sensor missing: device answered {reply.line!r} to {text!r}")
            raise DeviceReplyError(text, reply)
        return reply.payload

    # ------------------------------------------------------------------ commands

    def identify(self) -> Identity:
        """``*IDN?`` -> Identity (also remembered as ``self.identity``)."""
        try:
            self.identity = parse_identity(self.query("*IDN?"))
        except ProtocolError as exc:
            raise DeviceError(f"*IDN?: {exc}") from exc
        return self.identity

    def ping(self, timeout_s: float | None = None) -> None:
        """``PING`` -> ``OK PONG``; raises DeviceError otherwise."""
        payload = self.query("PING", timeout_s=timeout_s)
        if payload != "PONG":
            raise DeviceError(f"PING answered {payload!r}, expected 'PONG'")

    def _flush_device_line(self) -> None:
        """Send a bare LF: ends any partial (possibly garbage-poisoned) line in the device's
        input so that the next command starts clean. An empty line gets no reply; a poisoned
        one gets an ERR that is discarded with the rest of the input."""
        self._write(b"\n")
        self._drain()

    def _drain(self, max_s: float = 1.0) -> None:
        """Read and drop input until one bounded read (<= POLL_S) returns nothing, or
        ``max_s`` passes (a device that keeps talking)."""
        deadline = time.monotonic() + max_s
        self._rx.clear()
        while self._read_some() and time.monotonic() < deadline:
            pass
        self._discard_input()

    def sync(self, *, attempts: int = 2) -> None:
        """Discard stale input and PING until it answers (a cheap resynchronisation)."""
        last: DeviceError | None = None
        for _ in range(attempts):
            self._flush_device_line()
            try:
                self.ping()
                return
            except DeviceError as exc:
                last = exc
        assert last is not None
        raise last

    def reset(self) -> None:
        """``*RST``: configuration back to the defaults (the baud is kept)."""
        self.query("*RST")
        self.frame_rate_hz = None

    def stat(self) -> dict[str, str]:
        """``STAT?`` fields (FRAMES, TICKS, TICKHZ, RXERR, RXOVF, CMDERR, BAUDFB, SENSOR, DEVID)."""
        return self._kv("STAT?")

    def conf(self) -> dict[str, str]:
        """``CONF?`` fields (ODR, RANGE, FULLRES, AXIS, SPI, BAUD, READMODE, PACING)."""
        return self._kv("CONF?")

    def _kv(self, command: str) -> dict[str, str]:
        try:
            return parse_kv(self.query(command))
        except ProtocolError as exc:
            raise DeviceError(f"{command}: {exc}") from exc

    def read_register(self, address: int) -> int:
        """``REG? 0x<aa>`` -> byte value."""
        try:
            return parse_hex_byte(self.query("REG?", f"0x{address:02X}"))
        except ProtocolError as exc:
            raise DeviceError(f"REG? 0x{address:02X}: {exc}") from exc

    def _require_sensor(self) -> None:
        if self.identity is None:
            self.identify()
        assert self.identity is not None
        if not self.identity.sensor_ok:
            raise SensorMissing(
                f"sensor missing: {self.ser.port} reports DEVID=0x{self.identity.devid:02X} "
                "(expected 0xE6 ADXL346 or 0xE5 ADXL345); check the sensor wiring"
            )

    # ------------------------------------------------------------------ configure

    def configure(self, spec: RunSpec, profile: Profile) -> ReadBack:
        """Apply a RunSpec (ODR, RANGE, FULLRES, AXIS, SPI, READMODE, PACING, then BAUD) and
        verify it by reading back REG? 0x2C/0x31/0x2D and CONF?. Raises ConfigMismatch."""
        self.profile = profile
        self._require_sensor()
        mcu = profile.mcu
        settings: list[tuple[str, object]] = [
            ("ODR", format_odr(spec.odr_hz)),
            ("RANGE", spec.range_g),
            ("FULLRES", 1 if spec.full_res else 0),
            ("AXIS", spec.axis.upper()),
            ("SPI", round(spec.spi_hz)),
            ("READMODE", spec.read_mode.upper()),
            ("PACING", spec.pacing.upper()),
        ]
        replies = {name: self.query(name, value) for name, value in settings}
        try:
            brr = timing.usart_brr(spec.usart_baud, mcu.usart_clock_hz)
            spi = timing.achieved_spi_hz(spec.spi_hz, mcu.spi_clock_source_hz)
        except ValueError as exc:
            raise DeviceError(str(exc)) from exc
        target = round(mcu.usart_clock_hz / brr)
        # Already talking at the achieved rate: no switch needed (CONF? below verifies it).
        same = int(self.ser.baudrate) == target
        achieved = target if same else self.set_baud(spec.usart_baud)
        replies["BAUD"] = str(achieved)
        expected_regs = adxl346.expected_registers(spec.odr_hz, spec.range_g, spec.full_res)
        regs = {addr: self.read_register(addr) for addr in expected_regs}
        conf = self.conf()
        expected_conf = {
            "ODR": format_odr(spec.odr_hz),
            "RANGE": str(spec.range_g),
            "FULLRES": "1" if spec.full_res else "0",
            "AXIS": spec.axis.upper(),
            "SPI": str(round(spi)),
            "BAUD": str(round(mcu.usart_clock_hz / brr)),
            "READMODE": spec.read_mode.upper(),
            "PACING": spec.pacing.upper(),
        }
        mismatches = [
            f"REG 0x{a:02X} = 0x{regs[a]:02X}, expected 0x{v:02X}"
            for a, v in expected_regs.items()
            if regs[a] != v
        ]
        mismatches += [
            f"CONF {k}={conf.get(k)!r}, expected {v!r}"
            for k, v in expected_conf.items()
            if conf.get(k) != v
        ]
        readback = ReadBack(
            registers=regs,
            expected_registers=expected_regs,
            conf=conf,
            expected_conf=expected_conf,
            replies=replies,
            achieved_baud=achieved,
            brr=brr,
            achieved_spi_hz=spi,
            mismatches=mismatches,
        )
        if mismatches:
            raise ConfigMismatch("configuration not verified: " + "; ".join(mismatches), readback)
        pred = timing.predict(
            profile, spec.odr_hz, spec.usart_baud, spec.spi_hz, spec.read_mode, spec.pacing
        )
        self.frame_rate_hz = pred.frame_rate_hz
        return readback

    def set_baud(self, baud: int) -> int:
        """Baud-switch handshake (docs/protocol.md); returns the achieved baud (bit/s).

        On failure the host reverts to the profile's default baud, waits for the device's
        fallback, checks it with PING and raises DeviceError saying the switch failed.
        """
        mcu = self.profile.mcu
        reply = self.query("BAUD", int(baud))
        try:
            achieved, _brr = parse_baud_reply(reply)
        except ProtocolError as exc:
            raise DeviceError(f"BAUD {baud}: {exc}") from exc
        t_switch = time.monotonic()
        self._set_host_baud(achieved)
        time.sleep(BAUD_SETTLE_S)
        self._discard_input()
        try:
            self.ping()
            return achieved
        except DeviceError as exc:
            first_error = exc
        # Failed: go back to the default rate and wait for the device's fallback.
        self._set_host_baud(mcu.default_baud)
        wait = mcu.baud_confirm_timeout_s - (time.monotonic() - t_switch) + 0.1
        if wait > 0:
            time.sleep(wait)
        self._flush_device_line()
        try:
            self.ping()
        except DeviceError as exc:
            raise DeviceError(
                f"baud switch to {baud} (achieved {achieved}) failed ({first_error}) and the "
                "device does not "
                f"answer at the default {mcu.default_baud} baud either ({exc})"
            ) from exc
        raise DeviceError(
            f"baud switch to {baud} (achieved {achieved}) failed: no answer at the new rate "
            f"({first_error}); "
            f"the device fell back to {mcu.default_baud} baud"
        )

    def _set_host_baud(self, baud: int) -> None:
        try:
            self.ser.baudrate = int(baud)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise DeviceError(f"cannot set {self.ser.port} to {baud} baud: {exc}") from exc

    def recover_baud(self, candidates: list[int]) -> int:
        """Find the rate (bit/s) the device answers at (host baud first, then ``candidates``,
        bit/s)."""
        tried: list[int] = []
        for baud in [int(self.ser.baudrate), *candidates]:
            if baud in tried:
                continue
            tried.append(baud)
            self._set_host_baud(baud)
            time.sleep(BAUD_SETTLE_S)
            try:
                self.sync(attempts=1)
                return baud
            except DeviceError:
                continue
        raise DeviceError(
            f"device on {self.ser.port} does not answer PING at "
            + ", ".join(map(str, tried))
            + " baud"
        )

    # ------------------------------------------------------------------ streams

    def stream_deadline_s(self, n_frames: int) -> float | None:
        """Default overall stream deadline (s): 2 x predicted duration + margins.

        Uses the frame rate predicted by the last configure(), else a conservative bound
        from the host baud (>= 60 bit times per frame). None for n_frames == 0 (until STOP).
        """
        if n_frames == 0:
            return None
        rate = self.frame_rate_hz or float(self.ser.baudrate) / 60.0
        return 2.0 * n_frames / rate + 2.0 * self.timeout_s + 1.0

    def stream(
        self,
        n_frames: int,
        *,
        on_chunk: Callable[[StreamProgress], None] | None = None,
        should_stop: Callable[[], bool] | None = None,
        deadline_s: float | None = None,
        stall_s: float | None = None,
    ) -> StreamResult:
        """``STREAM n`` and collect its payload until the END line.

        ``n_frames == 0`` streams until ``should_stop()`` returns True (then STOP). The overall
        ``deadline_s`` defaults to :meth:`stream_deadline_s`; ``stall_s`` (default
        max(2 s, 4 x timeout_s)) bounds the silence between bytes. Either expiring raises
        DeviceTimeout carrying the bytes received so far.
        """
        if self.identity is not None and not self.identity.sensor_ok:
            self._require_sensor()
        if deadline_s is None:
            deadline_s = self.stream_deadline_s(n_frames)
        stall = stall_s if stall_s is not None else max(2.0, 4.0 * self.timeout_s)
        start_utc = datetime.now(UTC)
        t0 = time.monotonic()
        self.query("STREAM", int(n_frames))
        # Anything already buffered after the OK line is stream payload.
        buf = self._rx
        self._rx = bytearray()
        times = array("d")  # compact: a 12 h stream may have ~10^6 chunks
        offsets = array("q")
        delivered = 0
        search_from = 0
        stopped = False
        stop_deadline: float | None = None
        last_data = time.monotonic()
        hold = END_HOLD
        end_at = -1
        end: EndLine | None = None
        garbled_end = False
        if buf:
            times.append(time.monotonic() - t0)
            offsets.append(len(buf))
        while True:
            end_at = buf.find(END_MARKER, search_from)
            if end_at >= 0 and buf.find(b"\n", end_at) >= 0:
                break
            if end_at < 0:
                search_from = max(0, len(buf) - len(END_MARKER) + 1)
            confirmed = len(buf) - hold if end_at < 0 else end_at
            if on_chunk is not None:
                new = bytes(buf[delivered:confirmed]) if confirmed > delivered else b""
                delivered = max(delivered, confirmed)
                on_chunk(StreamProgress(new, delivered, time.monotonic() - t0))
            now = time.monotonic()
            if not stopped and should_stop is not None and should_stop():
                self._write(encode_command("STOP"))
                stopped = True
                stop_deadline = now + 2.0 * self.timeout_s + 1.0
            if stop_deadline is not None and now > stop_deadline:
                raise DeviceTimeout(
                    f"no END line within {2.0 * self.timeout_s + 1.0:g} s of STOP "
                    f"({len(buf)} bytes received)",
                    bytes(buf),
                )
            if deadline_s is not None and now - t0 > deadline_s:
                raise DeviceTimeout(
                    f"stream of {n_frames} frames: no END line within {deadline_s:.1f} s "
                    f"({len(buf)} bytes received)",
                    bytes(buf),
                )
            if now - last_data > stall:
                raise DeviceTimeout(
                    f"stream of {n_frames} frames stalled: nothing received for {stall:g} s "
                    f"({len(buf)} bytes received)",
                    bytes(buf),
                )
            expected = STREAM_READ if n_frames == 0 else 3 * n_frames + 80 - len(buf)
            chunk = self._read_some(min(STREAM_READ, max(1, expected)))
            if chunk:
                last_data = time.monotonic()
                buf += chunk
                times.append(last_data - t0)
                offsets.append(len(buf))
                continue
            # The line went quiet: an END line whose "END " was garbled ends the stream too.
            found = _find_garbled_end(buf, delivered)
            if found is not None:
                cut, after, end = found
                garbled_end = True
                break
        if end is None:
            nl = buf.find(b"\n", end_at)
            end_line = bytes(buf[end_at:nl]).rstrip(b"\r")
            cut, after = end_at, nl + 1
            try:
                end = parse_end_line(end_line)
            except ProtocolError as exc:
                self._rx = bytearray(buf[after:])
                del buf[cut:]
                raise DeviceTimeout(f"stream ended with a garbled END line: {exc}", buf) from exc
        self._rx = bytearray(buf[after:])
        del buf[cut:]  # the payload, without copying it (a 12 h stream is ~414 MB)
        payload = buf
        if on_chunk is not None and len(payload) > delivered:
            on_chunk(StreamProgress(payload[delivered:], len(payload), time.monotonic() - t0))
        trailing: list[str] = []
        # A STOP that crossed a normal end is executed outside the stream: drain its OK.
        # Commands ignored during the stream produce one ERR 104 line after END.
        if (stopped and end.status != "STOPPED") or self._rx:
            with contextlib.suppress(DeviceTimeout):
                trailing.append(self._read_line(timeout_s=min(self.timeout_s, 0.5)))
        n_chunks = len(times)
        return StreamResult(
            requested_frames=n_frames,
            raw=payload,
            end=end,
            start_utc=start_utc,
            start_monotonic=t0,
            end_utc=datetime.now(UTC),
            chunk_times_s=np.frombuffer(times, dtype=np.float64).reshape(n_chunks).copy(),
            chunk_end_offsets=np.minimum(
                np.frombuffer(offsets, dtype=np.int64).reshape(n_chunks), len(payload)
            ),
            stopped=stopped,
            trailing_lines=trailing,
            garbled_end=garbled_end,
        )

    def stop(self) -> None:
        """``STOP`` outside a stream (answers ``OK``); harmless when nothing streams.

        If a stream is still running (e.g. after a timeout), its remaining payload and END
        line are drained and discarded.
        """
        self._write(encode_command("STOP"))
        deadline = time.monotonic() + 2.0 * self.timeout_s + 1.0
        while time.monotonic() < deadline:
            nl = self._rx.find(b"\n")
            if nl < 0:
                self._rx += self._read_some()
                continue
            line = bytes(self._rx[:nl]).rstrip(b"\r")
            del self._rx[: nl + 1]
            at = line.find(END_MARKER)
            if line == b"OK" or at >= 0:
                if at >= 0:
                    self._drain_after_end()
                return
        raise DeviceTimeout(f"no answer to STOP from {self.ser.port}", bytes(self._rx))

    def _drain_after_end(self) -> None:
        """After an END line: swallow one optional trailing line (ERR 104 / OK)."""
        try:
            self._read_line(timeout_s=min(self.timeout_s, 0.2))
        except DeviceTimeout:
            self._rx.clear()


_LENIENT_END = re.compile(rb"FRAMES=(\d+) TICKS=(\d+) TICKHZ=(\d+) STATUS=([A-Z]+)\r?\n")


def _find_garbled_end(buf: bytearray, delivered: int) -> tuple[int, int, EndLine] | None:
    """An END line damaged before ``FRAMES=`` (e.g. a dropped byte in ``END``), searched in
    the tail of a quiet stream: returns (payload end, index after the line, fields).

    The payload ends at the match minus the remnants of ``END `` (at most 4 bytes), never
    before ``delivered`` (bytes already handed to on_chunk stay payload).
    """
    start = max(delivered, len(buf) - END_HOLD)
    m = _LENIENT_END.search(buf, start)
    if m is None:
        return None
    cut = m.start()
    while cut > max(delivered, m.start() - 4) and buf[cut - 1] in b"END ":
        cut -= 1
    end = EndLine(int(m.group(1)), int(m.group(2)), int(m.group(3)), m.group(4).decode())
    return cut, m.end(), end


def frames_for_duration(duration_s: float, frame_rate_hz: float) -> int:
    """Frames to request for ``duration_s`` seconds at ``frame_rate_hz`` frames/s (>= 1)."""
    return max(1, math.ceil(duration_s * frame_rate_hz))
