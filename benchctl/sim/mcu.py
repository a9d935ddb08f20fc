"""The STM32F103's stream loop as vectorised timing (all times in s of device time).

Frame k of a stream that starts at ``ts``: its SPI read starts at ``read_k`` and its bytes
(3 in the paper format ``0xCC, DATAx0, DATAx1``, 5 in the checked format ``0xCC, SEQ, DATAx0,
DATAx1, CRC``) start at ``byte0_k = ts + spi_read + k x T`` (T =
:func:`benchctl.bench.timing.frame_period_s` of that byte count) and follow each other every
``bits_per_byte / baud``. Frame 0 reads at ``ts``; later frames read while the previous frame's
last byte shifts out (``spi_overlaps_tx``) or after it. DATAx0 is latched 8 SPI clocks into the
read (after the address byte); in ``pair`` mode DATAx1 is latched
:func:`benchctl.bench.timing.pair_sampling_offset_s` later, in ``burst`` mode at the same instant.
An MCU clock error (fault ``baud_skew_pct``) divides every MCU duration by ``clock_factor``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from benchctl.bench import timing
from benchctl.bench.checked import encode_checked
from benchctl.bench.config import McuProfile
from benchctl.sim.coupling import ReadCycles
from benchctl.sim.sensor import Adxl346Model

SYNC = 0xCC


@dataclass(frozen=True)
class FrameTiming:
    """Per-frame timing of one stream configuration (s, device time)."""

    period_s: float  # T: frame period
    byte_step_s: float  # one byte incl. idle bits (pacing)
    byte_wire_s: float  # the character itself (start..stop bit): arrival = start + this
    spi_read_s: float  # one sample read on SPI
    read_lead_s: float  # frame k>=1 reads at byte0_k - T + read_lead
    lo_latch_s: float  # DATAx0 latch, after read start
    hi_latch_s: float  # DATAx1 latch, after read start
    tick_hz: float  # MCU ticks per s of MCU time
    clock_factor: float  # true MCU clock / nominal
    frame_bytes: int = timing.FRAME_BYTES  # 3 paper, 5 checked

    def ticks(self, duration_s: float) -> int:
        """MCU ticks elapsed in ``duration_s`` of true time."""
        return round(duration_s * self.tick_hz * self.clock_factor)


def frame_timing(
    mcu: McuProfile,
    brr: int,
    spi_hz: float,
    read_mode: timing.ReadMode,
    pacing: timing.Pacing,
    clock_factor: float = 1.0,
    frame_bytes: int = timing.FRAME_BYTES,
) -> FrameTiming:
    """Timing of the stream loop for a BRR value, an achieved SPI clock (Hz) and the frame's
    byte count (3 paper, 5 checked)."""
    baud = mcu.usart_clock_hz / brr  # nominal achieved baud
    period = timing.frame_period_s(mcu, baud, spi_hz, read_mode, pacing, frame_bytes)
    step = timing.bits_per_byte(mcu, pacing) / baud
    spi = timing.spi_read_time_s(read_mode, spi_hz, mcu.spi_cs_gap_s)
    lead = (frame_bytes - timing.tx_hidden_bytes(pacing, mcu.spi_overlaps_tx)) * step
    lo = 8.0 / spi_hz
    pair = read_mode == "pair"
    hi = lo + (timing.pair_sampling_offset_s(spi_hz, mcu.spi_cs_gap_s) if pair else 0.0)
    c = clock_factor
    return FrameTiming(
        period_s=period / c,
        byte_step_s=step / c,
        byte_wire_s=mcu.byte_bits / baud / c,
        spi_read_s=spi / c,
        read_lead_s=lead / c,
        lo_latch_s=lo / c,
        hi_latch_s=hi / c,
        tick_hz=mcu.tick_hz,
        clock_factor=c,
        frame_bytes=frame_bytes,
    )


@dataclass
class FrameBlock:
    """Frames k0..k1-1 of a stream with their ground truth."""

    data: np.ndarray  # (n, 3) uint8: 0xCC, DATAx0, DATAx1 (checked: (n, 5) with SEQ, CRC)
    t_lo: np.ndarray  # DATAx0 latch times, s
    n_lo: np.ndarray  # update index latched into DATAx0 (-1: held/pre-epoch value)
    n_hi: np.ndarray  # update index latched into DATAx1


class StreamEngine:
    """Frames of one stream: sensor samples at the latch instants, bytes at wire times."""

    #: Frames generated per block when the wire asks for fewer.
    AHEAD_FRAMES = 4096

    def __init__(self, sensor: Adxl346Model, axis: str, ft: FrameTiming, ts: float) -> None:
        self.sensor = sensor
        self.axis = axis
        self.ft = ft
        self.ts = ts
        self._cache = np.zeros(0, dtype=np.uint8)
        self._ck0 = self._ck1 = 0

    def byte0_time(self, k: np.ndarray | int) -> np.ndarray | float:
        """Start time of frame k's first byte (s)."""
        return self.ts + self.ft.spi_read_s + np.asarray(k) * self.ft.period_s

    def read_start(self, k: np.ndarray) -> np.ndarray:
        """Start time of frame k's SPI read (s)."""
        r = self.byte0_time(k) - self.ft.period_s + self.ft.read_lead_s
        return np.where(k == 0, self.ts, r)

    def read_cycles(self) -> ReadCycles:
        """This stream's read cycles (SPI read and byte start times) for the interference model
        (:mod:`benchctl.sim.coupling`); the frame count stays open."""
        r0, r1 = self.read_start(np.array([0, 1], dtype=np.int64))
        return ReadCycles(
            read0_s=float(r0),
            read1_s=float(r1),
            byte0_s=float(self.byte0_time(0)),
            byte_step_s=self.ft.byte_step_s,
            period_s=self.ft.period_s,
        )

    def byte_arrival(self, b0: int, b1: int) -> np.ndarray:
        """Arrival (end of stop bit) of stream bytes b0..b1-1 at the host (s)."""
        b = np.arange(b0, b1, dtype=np.int64)
        k, j = np.divmod(b, self.ft.frame_bytes)
        return (
            self.ts + self.ft.spi_read_s + k * self.ft.period_s + j * self.ft.byte_step_s
            + self.ft.byte_wire_s
        )

    def arrival_of(self, b: int) -> float:
        """Arrival time (s) of stream byte b; equals ``byte_arrival(b, b + 1)[0]``."""
        k, j = divmod(b, self.ft.frame_bytes)
        return float(
            self.ts + self.ft.spi_read_s + np.float64(k) * self.ft.period_s
            + np.float64(j) * self.ft.byte_step_s + self.ft.byte_wire_s
        )

    def bytes_until(self, t: float) -> int:
        """Number of stream bytes whose arrival time is <= t (unbounded stream)."""
        base = self.ts + self.ft.spi_read_s + self.ft.byte_wire_s
        if t < base:
            return 0
        nb = self.ft.frame_bytes
        k = int((t - base) // self.ft.period_s)
        n = nb * k
        rem = t - base - k * self.ft.period_s
        n += min(nb, int(rem // self.ft.byte_step_s) + 1)
        # guard against floating point at exact boundaries
        while n > 0 and self.arrival_of(n - 1) > t:
            n -= 1
        while self.arrival_of(n) <= t:
            n += 1
        return n

    def frames(self, k0: int, k1: int) -> FrameBlock:
        """Frames k0..k1-1 (vectorised)."""
        k = np.arange(k0, k1, dtype=np.int64)
        r = self.read_start(k)
        t_lo = r + self.ft.lo_latch_s
        t_hi = r + self.ft.hi_latch_s
        lo, hi, n_lo, n_hi = self.sensor.data_bytes_indexed(self.axis, t_lo, t_hi)
        if self.ft.frame_bytes == 5:  # checked: SEQ = k mod 256, CRC-8/AUTOSAR
            return FrameBlock(encode_checked(lo, hi, k0 & 0xFF), t_lo, n_lo, n_hi)
        data = np.empty((len(k), 3), dtype=np.uint8)
        data[:, 0] = SYNC
        data[:, 1] = lo
        data[:, 2] = hi
        return FrameBlock(data, t_lo, n_lo, n_hi)

    def stream_bytes(self, b0: int, b1: int) -> np.ndarray:
        """Stream bytes b0..b1-1 (uint8). Small requests are served from a block of frames
        generated ahead (the sensor cannot change during a stream), so byte-wise reads of a
        stream stay cheap."""
        if b1 <= b0:
            return np.zeros(0, dtype=np.uint8)
        nb = self.ft.frame_bytes
        k0, k1 = b0 // nb, (b1 + nb - 1) // nb
        if not (self._ck0 <= k0 and k1 <= self._ck1):
            k_end = max(k1, k0 + self.AHEAD_FRAMES)
            self._cache = self.frames(k0, k_end).data.reshape(-1)
            self._ck0, self._ck1 = k0, k_end
        off = nb * self._ck0
        return self._cache[b0 - off : b1 - off]

    def frames_started_by(self, t: float) -> int:
        """Number of frames whose SPI read has started at or before t (s)."""
        if t < self.ts:
            return 0
        # read_start(k) = ts + spi + (k-1) T + lead for k >= 1
        x = (t - self.ts - self.ft.spi_read_s - self.ft.read_lead_s) / self.ft.period_s + 1
        return max(1, int(np.floor(x)) + 1)

    def end_time(self, n_frames: int) -> float:
        """When the last of ``n_frames`` frames has left the shift register (s)."""
        if n_frames <= 0:
            return self.ts
        nb = self.ft.frame_bytes
        return float(self.byte_arrival(nb * n_frames - 1, nb * n_frames)[0])
