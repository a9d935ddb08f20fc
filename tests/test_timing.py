"""The bench formulas against the reference tables (hardware-facts.md) and the paper bench."""

from __future__ import annotations

import math

import pytest

from benchctl.bench import adxl346, timing
from benchctl.bench.config import McuProfile, Profile, SensorProfile

# requested baud -> (BRR, achieved baud at 72 MHz), from the STM32F103 BRR table.
BRR_TABLE = {
    19200: (0x0EA6, 19200.0),
    57600: (0x04E2, 57600.0),
    102400: (0x02BF, 102418.2),
    102800: (0x02BC, 102857.1),
    103200: (0x02BA, 103151.9),
    103400: (0x02B8, 103448.3),
    103600: (0x02B7, 103597.1),
    103800: (0x02B6, 103746.4),
    105400: (0x02AB, 105417.3),
    115200: (0x0271, 115200.0),
    921600: (0x004E, 923076.9),
}

PAPER = Profile(
    mcu=McuProfile(byte_bits=10.0, tc_idle_bits=1.1, spi_overlaps_tx=True),
    sensor=SensorProfile(odr_clock_factor=0.972),
)


@pytest.mark.parametrize(("baud", "expected"), sorted(BRR_TABLE.items()))
def test_brr_table(baud: int, expected: tuple[int, float]) -> None:
    brr, achieved = expected
    assert timing.usart_brr(baud) == brr
    assert timing.achieved_baud(baud) == pytest.approx(achieved, abs=0.06)


def test_baud_limits() -> None:
    assert timing.achieved_baud(4_500_000) == 4_500_000
    with pytest.raises(ValueError, match="not reachable"):
        timing.usart_brr(5_000_000)
    with pytest.raises(ValueError, match="not reachable"):
        timing.usart_brr(1000)
    with pytest.raises(ValueError):
        timing.usart_brr(0)


@pytest.mark.parametrize(
    ("requested", "achieved"),
    [(2_250_000, 2_250_000), (5_000_000, 4_500_000), (20e6, 4_500_000), (1e6, 562_500),
     (281_250, 281_250)],
)
def test_spi_prescaler(requested: float, achieved: float) -> None:
    assert timing.achieved_spi_hz(requested) == achieved
    assert achieved <= adxl346.SPI_MAX_HZ


def test_spi_too_slow() -> None:
    with pytest.raises(ValueError, match="slowest"):
        timing.spi_divider(100_000)


def test_frame_period_paper_bench() -> None:
    # 33.3 bit times per frame; the SPI read hides under the last byte.
    period = timing.frame_period_s(PAPER.mcu, 57600.0, 2.25e6, "pair", "tc")
    assert period == pytest.approx(33.3 / 57600.0)
    # Back-to-back pacing: 30 bit times.
    assert timing.frame_period_s(PAPER.mcu, 57600.0, 2.25e6, "pair", "b2b") == pytest.approx(
        30 / 57600.0
    )


def test_frame_period_spi_not_hidden() -> None:
    mcu = McuProfile(spi_overlaps_tx=False, spi_cs_gap_s=1e-6, sensor_check_interval_s=0)
    spi = timing.spi_read_time_s("pair", 281_250, 1e-6)
    assert spi == pytest.approx(2 * (16 / 281_250 + 1e-6))
    period = timing.frame_period_s(mcu, 921_600, 281_250, "pair", "tc")
    assert period == pytest.approx(3 * 11.1 / 921_600 + spi)
    # TC: the read hides behind the last byte only
    mcu_ov = McuProfile(spi_overlaps_tx=True, sensor_check_interval_s=0)
    byte = 11.1 / 921_600
    assert timing.frame_period_s(mcu_ov, 921_600, 281_250, "pair", "tc") == pytest.approx(
        3 * byte + spi - byte
    )
    # B2B: the last byte is written when the one before it enters the shift register, so the
    # read hides behind two bytes (issue 23: one byte predicted 37.889 µs, the SIL does 32.50)
    b2b = 10.0 / 923_076.9
    assert timing.frame_period_s(mcu_ov, 923_076.9, 281_250, "pair", "b2b") == pytest.approx(
        3 * b2b + spi - 2 * b2b
    )
    assert timing.frame_period_s(mcu_ov, 923_076.9, 2.25e6, "pair", "b2b") == pytest.approx(
        32.5e-6, rel=1e-6
    )
    assert [timing.tx_hidden_bytes(p, ov) for p in ("tc", "b2b") for ov in (True, False)] == [
        1, 0, 2, 0]


def _firmware_mean_period(base_s: float, extra_s: float, interval_s: float,
                          slots: int = 20000) -> float:
    """The firmware's rule stepped slot by slot (as core/fw.c check_due does it, in real
    numbers): check in the slot where the time since the last check plus the last slot's
    length reaches the interval; a check slot lasts base + extra. Mean slot length between the
    first and the last check (whole cycles)."""
    t = t_check = 0.0
    last = base_s
    checks: list[tuple[int, float]] = []
    for j in range(slots):
        check = (t - t_check) + last >= interval_s
        if check:
            t_check = t
            checks.append((j, t))
        length = base_s + (extra_s if check else 0.0)
        t += length
        last = length
    (j0, t0), (j1, t1) = checks[0], checks[-1]
    return (t1 - t0) / (j1 - j0)


@pytest.mark.parametrize(
    ("baud", "spi", "mode", "pacing", "fmt"),
    [(921_600, 281_250, "pair", "tc", "paper"), (921_600, 562_500, "burst", "b2b", "paper"),
     (921_600, 4.5e6, "burst", "tc", "paper"), (460_800, 1.125e6, "pair", "b2b", "checked"),
     (1200, 281_250, "pair", "tc", "checked"), (9600, 281_250, "pair", "b2b", "paper")],
)
def test_frame_period_includes_the_sensor_check(
    baud: int, spi: float, mode: str, pacing: str, fmt: str
) -> None:
    mcu = McuProfile()  # sensor check every 40 ms at most
    assert mcu.sensor_check_interval_s == 0.04
    achieved = timing.achieved_baud(baud)
    n = 5 if fmt == "checked" else 3
    byte = timing.bits_per_byte(mcu, pacing) / achieved  # type: ignore[arg-type]
    hidden = (1 if pacing == "tc" else 2) * byte
    s = timing.spi_read_time_s(mode, spi, 1e-6)  # type: ignore[arg-type]
    c = 4 * (16 / spi + 1e-6)  # DEVID, BW_RATE, POWER_CTL, DATA_FORMAT
    base = n * byte + max(0.0, s - hidden)
    extra = max(0.0, s + c - hidden) - max(0.0, s - hidden)
    got = timing.frame_period_s(mcu, achieved, spi, mode, pacing, n)  # type: ignore[arg-type]
    assert got == pytest.approx(_firmware_mean_period(base, extra, 0.04), rel=1e-9)
    off = McuProfile(sensor_check_interval_s=0)
    assert timing.frame_period_s(off, achieved, spi, mode, pacing, n) == pytest.approx(base)  # type: ignore[arg-type]
    # at most one check per 40 ms: its share of the period is at most extra x T / 40 ms
    assert got - base <= extra * max(got / 0.04, 1.0) + 1e-15


def test_check_cycle_frames() -> None:
    assert timing.check_cycle_frames(1e-3, 0.0, 0.04) == 39  # 40 x 1 ms: the 39th slot
    assert timing.check_cycle_frames(0.03, 0.001, 0.04) == 1  # a slot of 30 ms: every one
    assert timing.check_cycle_frames(0.015, 0.0, 0.04) == 2
    assert timing.check_cycle_frames(36e-6, 12e-6, 0.04) == math.ceil((0.04 - 12e-6) / 36e-6) - 1


@pytest.mark.parametrize(
    ("odr", "baud", "bits_per_s", "repeats", "rate"),
    [(25, 57600, 42000, 72, 24.31), (25, 19200, 14000, 24, 24.31), (100, 19200, 14000, 6, 97.22)],
)
def test_paper_table(odr: float, baud: int, bits_per_s: float, repeats: int, rate: float) -> None:
    p = timing.predict(PAPER, odr, baud, 2.25e6, "pair", "tc")
    assert p.payload_bits_per_s == pytest.approx(bits_per_s, rel=0.02)
    assert p.update_rate_hz == pytest.approx(rate, rel=0.002)
    assert p.repeats is not None
    assert p.repeats == pytest.approx(repeats, rel=0.02)
    assert not p.undersampled
    # The published formula with the published integer repeats: actual update rate =
    # bits/s / (24 x repeats) gives the published rate from the predicted bits/s.
    assert p.payload_bits_per_s / (24 * repeats) == pytest.approx(rate, rel=0.02)


def test_baud_sweep_beat_crosses_zero() -> None:
    beats = {}
    for baud in range(102_000, 106_001, 400):
        p = timing.predict(PAPER, 3200, baud, 2.25e6, "pair")
        beats[baud] = (p.frame_rate_hz - p.update_rate_hz, p.undersampled)
    signs = {math.copysign(1, b) for b, _ in beats.values()}
    assert signs == {-1.0, 1.0}
    for d, under in beats.values():
        assert under == (d < 0)
    p = timing.predict(PAPER, 3200, 102_400, 2.25e6, "pair")
    assert p.beat_hz == pytest.approx(abs(102_418.18 / 33.3 - 3110.4), abs=0.01)
    assert p.repeats is None


def test_uart_tolerance() -> None:
    assert timing.uart_compatible(115200, 115200 * 1.029)
    assert not timing.uart_compatible(115200, 115200 * 1.05)


def test_adxl346_tables() -> None:
    assert adxl346.RATE_CODES[0xF] == 3200
    assert adxl346.RATE_CODES[0x0] == pytest.approx(0.09765625)
    assert adxl346.rate_code(0.39) == 0x2
    assert adxl346.rate_code(3.13) == 0x5
    assert adxl346.rate_code(12.5) == 0x7
    with pytest.raises(ValueError, match=r"allowed: 0\.10"):
        adxl346.rate_code(3000)
    assert adxl346.lsb_per_g(2, True) == 256
    assert adxl346.lsb_per_g(16, False) == 32
    assert adxl346.resolution_bits(16, True) == 13
    assert adxl346.lsb_forced_zero(3200, 16, True)
    assert adxl346.lsb_forced_zero(1600, 2, False)
    assert not adxl346.lsb_forced_zero(1600, 4, False)
    assert not adxl346.lsb_forced_zero(800, 2, True)
    assert adxl346.expected_registers(3200, 4, True) == {0x2C: 0x0F, 0x31: 0x09, 0x2D: 0x08}


@pytest.mark.parametrize(
    ("odr", "baud", "beat", "k", "regime"),
    [
        (3200, 104000, 14.112, 1, "repeat"),   # near synchronism: |f_r - f_u|
        (3200, 100000, 107.397, 1, "skip"),
        (3200, 93000, 316.909, 1, "skip"),
        (1600, 57600, 174.530, 1, "repeat"),
        (3200, 57600, 349.059, 2, "repeat"),   # |f_u - 2 f_r|, not |f_r - f_u| = 1380.7
        (800, 57600, 777.600, 0, "oversampled"),  # ≥ 2 reads per update: the update rate
    ],
)
def test_beat_is_the_distance_to_the_nearest_multiple(
    odr: float, baud: int, beat: float, k: int, regime: str
) -> None:
    p = timing.predict(PAPER, odr, baud, 2.25e6, "pair")
    assert p.beat_hz == pytest.approx(beat, abs=1e-3)
    assert (p.alias_order, p.regime) == (k, regime)
    assert p.beat_hz == pytest.approx(abs(p.update_rate_hz - k * p.frame_rate_hz))
    assert p.beat_hz <= p.frame_rate_hz / 2


def test_beat_functions() -> None:
    assert timing.alias_order(1000.0, 2490.0) == 2
    assert timing.beat_hz(1000.0, 2490.0) == pytest.approx(490.0)
    assert timing.beat_hz(1000.0, 1990.0) == pytest.approx(10.0)
    assert timing.beat_regime(1000.0, 1990.0) == "repeat"
    assert timing.beat_regime(1000.0, 2010.0) == "skip"
    assert timing.beat_regime(1000.0, 2000.0) == "locked"
    assert timing.beat_regime(1000.0, 400.0) == "oversampled"
    assert timing.beat_hz(1000.0, 400.0) == pytest.approx(400.0)
