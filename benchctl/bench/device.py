"""Device client: the firmware command protocol over ANY pyserial object.

:class:`Device` = session (:mod:`benchctl.bench.session`: commands, replies, errors) + streams
(:mod:`benchctl.bench.streaming`) + configuration of one run with read-back verification and
the baud-switch handshake (here). It knows nothing about what is behind the pyserial object.
Every read is bounded: replies by ``timeout_s``, streams by an overall deadline derived from
their predicted duration.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol

import serial

from benchctl.bench import adxl346, timing
from benchctl.bench.config import Profile
from benchctl.bench.protocol import (
    ProtocolError,
    format_odr,
    parse_baud_reply,
)
from benchctl.bench.session import BAUD_SETTLE_S, DeviceError
from benchctl.bench.streaming import StreamingSession


class RunSettings(Protocol):
    """The acquisition settings :meth:`Device.configure` applies (a campaign's ``RunSpec``
    has them): ODR Hz (nominal), SPI clock Hz and USART baud bit/s (requested), axis, range g,
    full resolution, read mode (pair/burst), pacing (tc/b2b), stream frame format
    (paper/checked)."""

    @property
    def odr_hz(self) -> float: ...
    @property
    def spi_hz(self) -> float: ...
    @property
    def usart_baud(self) -> int: ...
    @property
    def axis(self) -> str: ...
    @property
    def range_g(self) -> int: ...
    @property
    def full_res(self) -> bool: ...
    @property
    def read_mode(self) -> str: ...
    @property
    def pacing(self) -> str: ...
    @property
    def frame_format(self) -> str: ...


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
    ``mismatches``: one text per difference (empty when verified); ``notes``: remarks (a first
    read-back that did not match and was read again: one damaged reply is line noise, the
    same difference twice is a wrong configuration).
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
    notes: list[str] = field(default_factory=list)  # e.g. a read-back that had to be repeated
    clock: str | None = None  # STAT? CLK: HSE, HSI, or None when the device does not say

    @property
    def ok(self) -> bool:
        return not self.mismatches

    @property
    def on_hsi(self) -> bool:
        """The MCU runs on its internal RC oscillator (``STAT? CLK=HSI``): every rate it makes
        (baud, SPI clock, TICKS) is off by that oscillator's error."""
        return self.clock == "HSI"


#: What a run on the HSI means (docs/protocol.md, STAT? CLK; the STM32F103's HSI is trimmed to
#: ±1 % at 25 °C, −2 … +2.5 % over temperature).
HSI_NOTE = ("the MCU runs on its HSI RC oscillator (STAT? CLK=HSI: HSE or PLL did not start): "
            "its baud, SPI clock and TICKS are off by the HSI's error (±1 % at 25 °C, up to "
            "−2 … +2.5 % over temperature), which the MCU's own counters cannot see; the run "
            "is checked against the host's clock instead")


class Device(StreamingSession):
    """The firmware protocol on a pyserial object (real, rfc2217, socket, URL handler...).

    ``timeout_s`` bounds every reply (s); ``profile`` gives the default baud and the baud-switch
    confirm timeout (and is replaced by the one passed to :meth:`configure`).
    """

    def configure(self, spec: RunSettings, profile: Profile) -> ReadBack:
        """Apply run settings (ODR, RANGE, FULLRES, AXIS, SPI, READMODE, PACING, FRAME, then
        BAUD) and verify it by reading back REG? 0x2C/0x31/0x2D and CONF? (once more when
        the first read-back differs). Raises ConfigMismatch when the second one differs too.
        ``STAT? CLK`` is kept in the read-back; ``HSI`` adds :data:`HSI_NOTE` to its notes."""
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
            ("FRAME", spec.frame_format.upper()),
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
        expected_conf = {
            "ODR": format_odr(spec.odr_hz),
            "RANGE": str(spec.range_g),
            "FULLRES": "1" if spec.full_res else "0",
            "AXIS": spec.axis.upper(),
            "SPI": str(round(spi)),
            "BAUD": str(round(mcu.usart_clock_hz / brr)),
            "READMODE": spec.read_mode.upper(),
            "PACING": spec.pacing.upper(),
            "FRAME": spec.frame_format.upper(),
        }
        regs, conf, mismatches = self._read_back(expected_regs, expected_conf)
        clock = self.stat().get("CLK")
        notes: list[str] = [HSI_NOTE] if clock == "HSI" else []
        if mismatches:  # once more: a reply damaged on the line is not a wrong configuration
            first = mismatches
            regs, conf, mismatches = self._read_back(expected_regs, expected_conf)
            if not mismatches:
                notes.append("configuration read back again after a first read-back that did "
                             f"not match ({'; '.join(first)}): the second read agrees")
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
            notes=notes,
            clock=clock,
        )
        if mismatches:
            why = "; ".join(mismatches)
            if clock == "HSI":
                why += (f" ({HSI_NOTE.split(':')[0]}: the profile's usart_clock_hz/"
                        "spi_clock_source_hz do not describe it)")
            raise ConfigMismatch("configuration not verified: " + why, readback)
        pred = timing.predict(
            profile, spec.odr_hz, spec.usart_baud, spec.spi_hz, spec.read_mode, spec.pacing,
            spec.frame_format,
        )
        self.frame_rate_hz = pred.frame_rate_hz
        self.frame_bytes = pred.frame_bytes
        return readback

    def _read_back(self, expected_regs: dict[int, int], expected_conf: dict[str, str]
                   ) -> tuple[dict[int, int], dict[str, str], list[str]]:
        """(registers, CONF? fields, one text per difference from the expectations)."""
        regs = {addr: self.read_register(addr) for addr in expected_regs}
        conf = self.conf()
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
        return regs, conf, mismatches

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
