"""The bench's physics as formulas (pure). Used by the planner, the simulator and the report.

Conventions: frequencies in Hz, times in s, baud in bit/s. "Frame" = one stream frame: 3
bytes ``0xCC, DATAx0, DATAx1`` in the paper format, 5 bytes ``0xCC, SEQ, DATAx0, DATAx1, CRC``
in the checked format (:mod:`benchctl.bench.frames`); "update" = one new sample in the ADXL346
data registers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from benchctl.bench.adxl346 import SPI_MAX_HZ, nominal_odr_hz
from benchctl.bench.config import McuProfile, Profile
from benchctl.bench.frames import DEFAULT_FRAME_FORMAT, FrameFormat, frame_bytes

ReadMode = Literal["pair", "burst"]
Pacing = Literal["tc", "b2b"]
Regime = Literal["oversampled", "repeat", "skip", "locked"]

FRAME_BYTES = 3  # the paper format; frame_bytes(frame_format) in general
#: The bench's convention: received payload bits/s = 24 x frames/s (the paper's 3-byte frame;
#: kept for the checked format too, so payload rates compare across formats).
PAYLOAD_BITS_PER_FRAME = 24
BRR_MIN = 16
BRR_MAX = 0xFFFF
SPI_DIVIDERS = (2, 4, 8, 16, 32, 64, 128, 256)
#: Tolerance of a UART receiver to a baud mismatch between the two ends (relative).
UART_TOLERANCE = 0.03
#: Register reads of the firmware's mid-stream sensor check (DEVID + the three read back).
SENSOR_CHECK_READS = 4


def usart_brr(baud: float, usart_clock_hz: float = 72e6) -> int:
    """BRR register value (12.4 fixed-point USARTDIV, 16x oversampling) = round(fck / baud).

    ``baud`` in bit/s, ``usart_clock_hz`` (fck) in Hz. Raises ValueError when the baud cannot
    be reached (BRR outside 16..0xFFFF).
    """
    if baud <= 0:
        raise ValueError(f"baud must be positive, got {baud!r}")
    brr = math.floor(usart_clock_hz / baud + 0.5)
    if not BRR_MIN <= brr <= BRR_MAX:
        lo = usart_clock_hz / BRR_MAX
        hi = usart_clock_hz / BRR_MIN
        raise ValueError(f"baud {baud:g} not reachable (allowed {lo:.0f}..{hi:.0f} at this clock)")
    return brr


def achieved_baud(baud: float, usart_clock_hz: float = 72e6) -> float:
    """The real baud (bit/s) the USART produces for a requested baud: fck / BRR."""
    return usart_clock_hz / usart_brr(baud, usart_clock_hz)


def baud_error(baud: float, usart_clock_hz: float = 72e6) -> float:
    """Relative error of the achieved baud against the requested one (e.g. +1.8e-4)."""
    return achieved_baud(baud, usart_clock_hz) / baud - 1.0


def spi_divider(requested_hz: float, clock_hz: float = 72e6, max_hz: float = SPI_MAX_HZ) -> int:
    """Smallest SPI1 prescaler (2..256) whose clock is <= min(requested, max_hz).

    ``requested_hz``, ``clock_hz`` (SPI kernel clock) and ``max_hz`` in Hz. Raises ValueError
    when even /256 is faster than requested.
    """
    limit = min(requested_hz, max_hz)
    for div in SPI_DIVIDERS:
        if clock_hz / div <= limit * (1 + 1e-9):
            return div
    raise ValueError(
        f"SPI clock {requested_hz:g} Hz below the slowest setting {clock_hz / 256:g} Hz"
    )


def achieved_spi_hz(
    requested_hz: float, clock_hz: float = 72e6, max_hz: float = SPI_MAX_HZ
) -> float:
    """SPI clock (Hz) the firmware will use for a requested clock."""
    return clock_hz / spi_divider(requested_hz, clock_hz, max_hz)


def spi_transactions(read_mode: ReadMode) -> list[int]:
    """Bytes on the SPI bus per transaction for one sample read.

    ``burst``: one multi-byte transaction (address + 2 data bytes).
    ``pair``: two single-byte transactions (address + 1 data byte each), low byte first.
    """
    return [3] if read_mode == "burst" else [2, 2]


def spi_read_time_s(read_mode: ReadMode, spi_hz: float, cs_gap_s: float) -> float:
    """Time (s) for one sample read on SPI, including chip-select gaps."""
    return sum(8 * n / spi_hz + cs_gap_s for n in spi_transactions(read_mode))


def pair_sampling_offset_s(spi_hz: float, cs_gap_s: float) -> float:
    """Time (s) between sampling DATAx0 and DATAx1 in ``pair`` read mode (0 in burst mode).

    Each data byte is latched at the end of its transaction, so the high byte is sampled one
    transaction (2 bytes + CS gap) after the low byte.
    """
    return 8 * 2 / spi_hz + cs_gap_s


def bits_per_byte(mcu: McuProfile, pacing: Pacing) -> float:
    """UART bit times one byte occupies on the wire, idle time included."""
    idle = mcu.tc_idle_bits if pacing == "tc" else mcu.b2b_idle_bits
    return mcu.byte_bits + idle


def tx_hidden_bytes(pacing: Pacing, spi_overlaps_tx: bool = True) -> int:
    """Byte times of transmission the next sample's SPI read can hide behind (0 without
    overlap). The read starts right after the frame's last byte is written to the USART's data
    register: under TC pacing the previous byte has left the line, so only the last byte is
    still to go (1); under B2B the last byte is written as soon as TXE is set, i.e. when the
    byte before it has just moved into the shift register, so two are (2: data register +
    shift register)."""
    if not spi_overlaps_tx:
        return 0
    return 1 if pacing == "tc" else 2


def sensor_check_time_s(spi_hz: float, cs_gap_s: float) -> float:
    """SPI time (s) of the firmware's mid-stream sensor check: DEVID, BW_RATE, POWER_CTL and
    DATA_FORMAT, one single-byte read (2 bytes on the bus) each, with a CS gap each."""
    return SENSOR_CHECK_READS * (8 * 2 / spi_hz + cs_gap_s)


def check_cycle_frames(period_s: float, extra_s: float, interval_s: float) -> int:
    """Frames per mid-stream check cycle at a steady frame period ``period_s`` (s) when a
    check adds ``extra_s`` (s) to its frame slot. The firmware runs the check in the slot
    where waiting one more slot (the last slot's duration) would let more than
    ``interval_s`` pass since the previous check, so slot m after a check comes at
    m·T + X and is a check slot when m·T + X plus the last slot (T + X for m = 1, T after)
    reaches the interval."""
    t, x = period_s, extra_s
    if 2.0 * (t + x) >= interval_s:
        return 1
    return max(2, math.ceil((interval_s - x) / t - 1e-12) - 1)


def frame_period_s(
    mcu: McuProfile, baud: float, spi_hz: float, read_mode: ReadMode, pacing: Pacing = "tc",
    n_bytes: int = FRAME_BYTES,
) -> float:
    """MCU frame period (s), averaged over a long stream: ``n_bytes`` bytes on the wire (3
    paper, 5 checked) plus whatever SPI time is not hidden behind transmission, plus the share
    of the periodic sensor check.

    ``baud`` is the *achieved* baud, ``spi_hz`` the achieved SPI clock (Hz). With
    ``spi_overlaps_tx`` the next sample's SPI read S runs while the frame's last
    :func:`tx_hidden_bytes` bytes (1 under TC, 2 under B2B) are still to be sent, and only the
    part of S longer than that, H, adds time: T = n·b + max(0, S − H), b = bits per byte /
    baud. Every ``mcu.sensor_check_interval_s`` or less the firmware adds the sensor check C
    (:func:`sensor_check_time_s`) to one slot, which costs X = max(0, S + C − H) − max(0,
    S − H) there, so the mean period is T + X / N with N = :func:`check_cycle_frames`.
    """
    byte_time = bits_per_byte(mcu, pacing) / baud
    spi_time = spi_read_time_s(read_mode, spi_hz, mcu.spi_cs_gap_s)
    hidden = tx_hidden_bytes(pacing, mcu.spi_overlaps_tx) * byte_time
    period = n_bytes * byte_time + max(0.0, spi_time - hidden)
    if mcu.sensor_check_interval_s <= 0:
        return period
    check = sensor_check_time_s(spi_hz, mcu.spi_cs_gap_s)
    extra = max(0.0, spi_time + check - hidden) - max(0.0, spi_time - hidden)
    if extra <= 0:
        return period
    return period + extra / check_cycle_frames(period, extra, mcu.sensor_check_interval_s)


def update_rate_hz(odr_hz: float, odr_clock_factor: float) -> float:
    """True sensor update rate (Hz): nominal ODR x the sensor's clock factor."""
    return nominal_odr_hz(odr_hz) * odr_clock_factor


def payload_bits_per_s(frame_rate_hz: float) -> float:
    """Received payload bits/s as the bench counts them: 24 bits per frame."""
    return PAYLOAD_BITS_PER_FRAME * frame_rate_hz


def alias_order(frame_rate_hz: float, update_rate_hz_: float) -> int:
    """k = round(f_update / f_read): the multiple of the read rate nearest the update rate."""
    return math.floor(update_rate_hz_ / frame_rate_hz + 0.5)


def beat_hz(frame_rate_hz: float, update_rate_hz_: float) -> float:
    """Beat |f_update - k·f_read| (Hz), k = :func:`alias_order`: the distance of the update rate
    to the nearest multiple of the read rate. The torn-read and repeat/skip pattern repeats at
    this frequency; = |f_read - f_update| only for k = 1 (near synchronism), = f_update for
    k = 0 (≥ 2 reads per update). The sample-PSD comb of read-synchronous interference has this
    spacing only for k ≥ 1 (:func:`read_sync_comb_hz`)."""
    k = alias_order(frame_rate_hz, update_rate_hz_)
    return abs(update_rate_hz_ - k * frame_rate_hz)


def read_sync_comb_hz(frame_rate_hz: float, update_rate_hz_: float) -> tuple[float, int]:
    """(Δ Hz, c): spacing from 0 Hz of the comb a read-synchronous disturbance puts into the
    sample PSD (sampled at the updates, read at f_read): the beat when f_update ≥ f_read,
    |f_read − n·f_update| with n = round(f_read/f_update) when reads oversample. ``c`` is how
    much an error of the update rate moves Δ (1, resp. n). See
    :mod:`benchctl.analysis.comb.expect`."""
    f_r, f_u = float(frame_rate_hz), float(update_rate_hz_)
    if f_u <= 0 or f_r <= 0:
        raise ValueError("rates must be positive")
    if f_u >= f_r:
        return beat_hz(f_r, f_u), 1
    n = math.floor(f_r / f_u + 0.5)
    return abs(f_r - n * f_u), n


def beat_regime(frame_rate_hz: float, update_rate_hz_: float) -> Regime:
    """``oversampled`` (k = 0), ``repeat`` (f_update < k·f_read: one update fewer per beat
    period — for k = 1 a sample repeats), ``skip`` (f_update > k·f_read: one more update skipped
    per beat period) or ``locked`` (f_update = k·f_read exactly)."""
    k = alias_order(frame_rate_hz, update_rate_hz_)
    if k == 0:
        return "oversampled"
    d = update_rate_hz_ - k * frame_rate_hz
    return "repeat" if d < 0 else "skip" if d > 0 else "locked"


def uart_compatible(
    host_baud: float, device_baud: float, tolerance: float = UART_TOLERANCE
) -> bool:
    """Whether a UART at ``host_baud`` can receive a UART at ``device_baud`` without garbage.

    Both rates in bit/s; ``tolerance`` is the largest relative rate difference (0.03 = ±3 %).
    """
    return abs(host_baud / device_baud - 1.0) <= tolerance


@dataclass(frozen=True)
class Prediction:
    """What the profile predicts for one configuration.

    Units in the names: ``_hz`` Hz, ``_s`` s, ``payload_bits_per_s`` bit/s; ``achieved_baud``
    bit/s; ``baud_error`` relative (achieved / requested - 1); ``brr`` the USART BRR value;
    ``beat_hz`` = |update rate - k·frame rate| with ``alias_order`` k = round(update rate /
    frame rate) and ``regime`` (:func:`beat_regime`); ``comb_spacing_hz`` the spacing of a
    read-synchronous comb in the sample PSD (:func:`read_sync_comb_hz`; the beat unless reads
    oversample); ``frame_bytes`` the bytes per frame of the frame format (3 paper, 5 checked).
    """

    brr: int
    achieved_baud: float
    baud_error: float
    achieved_spi_hz: float
    frame_period_s: float
    frame_rate_hz: float
    payload_bits_per_s: float
    update_rate_hz: float
    repeats: float | None  # mean frames per update; None when undersampled
    undersampled: bool  # reads slower than updates: some updates are never seen
    beat_hz: float
    alias_order: int
    regime: Regime
    frame_bytes: int = FRAME_BYTES
    comb_spacing_hz: float = 0.0


def predict(
    profile: Profile,
    odr_hz: float,
    usart_baud: float,
    spi_hz: float,
    read_mode: ReadMode,
    pacing: Pacing = "tc",
    frame_format: FrameFormat | str = DEFAULT_FRAME_FORMAT,
) -> Prediction:
    """Everything the bench profile predicts for one run configuration.

    ``odr_hz``: nominal ODR, Hz; ``usart_baud``: requested baud, bit/s; ``spi_hz``: requested
    SPI clock, Hz; ``frame_format``: ``paper`` (3 bytes per frame) or ``checked`` (5), so the
    read rate is baud / (bytes per frame x bit times per byte) when the SPI read is hidden.
    """
    mcu = profile.mcu
    brr = usart_brr(usart_baud, mcu.usart_clock_hz)
    baud = mcu.usart_clock_hz / brr
    spi = achieved_spi_hz(spi_hz, mcu.spi_clock_source_hz)
    n_bytes = frame_bytes(frame_format)
    period = frame_period_s(mcu, baud, spi, read_mode, pacing, n_bytes)
    f_read = 1.0 / period
    f_upd = update_rate_hz(odr_hz, profile.sensor.odr_clock_factor)
    under = f_read < f_upd
    return Prediction(
        brr=brr,
        achieved_baud=baud,
        baud_error=baud / usart_baud - 1.0,
        achieved_spi_hz=spi,
        frame_period_s=period,
        frame_rate_hz=f_read,
        payload_bits_per_s=payload_bits_per_s(f_read),
        update_rate_hz=f_upd,
        repeats=None if under else f_read / f_upd,
        undersampled=under,
        beat_hz=beat_hz(f_read, f_upd),
        alias_order=alias_order(f_read, f_upd),
        regime=beat_regime(f_read, f_upd),
        frame_bytes=n_bytes,
        comb_spacing_hz=read_sync_comb_hz(f_read, f_upd)[0],
    )
