"""The Cortex-M3 images under qemu-system-arm -M stm32vldiscovery (8 KB RAM, no RCC/DWT model,
SPI reads 0): the QEMU build (fake ADXL346 linked in place of SPI) end to end, and the plain
Blue Pill image reporting the missing sensor. Driven over socket:// with -icount shift=3."""

from __future__ import annotations

import re
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from test_firmware_support import (
    FW_ELF,
    QEMU_ELF,
    cmd,
    elf_symbol,
    make,
    qemu_serial,
    qemu_session,
    require,
)

from benchctl.bench import adxl346
from benchctl.bench.protocol import decode_frames
from benchctl.bench.session import BAUD_SETTLE_S

pytestmark = pytest.mark.firmware


@pytest.fixture(autouse=True)
def _built() -> None:
    require("make", "arm-none-eabi-gcc", "qemu-system-arm")
    make("fw-qemu")


def _end(line: bytes) -> dict[str, str]:
    text = line.decode().strip()
    assert text.startswith("END "), text
    return dict(kv.split("=") for kv in text.split()[1:])


def test_qemu_build_identify_configure_stream_stop() -> None:
    with qemu_serial(QEMU_ELF) as ser:
        idn = cmd(ser, "*IDN?")
        assert re.fullmatch(r"OK benchctl-fw,1\.0\.0,[^,]+,stm32vldiscovery-qemu,DEVID=0xE6", idn)
        assert cmd(ser, "ODR 800") == "OK 800"
        assert cmd(ser, "AXIS Z") == "OK Z"
        assert cmd(ser, "READMODE BURST") == "OK BURST"
        assert cmd(ser, "REG? 0x2C") == "OK 0x0D"
        assert cmd(ser, "STREAM 400") == "OK STREAM 400"
        raw = ser.read(1200)
        end = _end(ser.readline())
        assert end["FRAMES"] == "400" and end["STATUS"] == "DONE"
        res = decode_frames(raw)
        assert len(res.samples) == 400
        assert np.mean(res.samples / adxl346.FULL_RES_LSB_PER_G) == pytest.approx(1.0, abs=0.02)
        # MCU-side rate from the END line: 33.3 bit times per frame at 115200 baud
        rate = 400 * int(end["TICKHZ"]) / int(end["TICKS"])
        assert rate == pytest.approx(115200 / 33.3, rel=0.02)
        # until STOP
        assert cmd(ser, "STREAM 0") == "OK STREAM 0"
        first = ser.read(300)
        assert first[:1] == b"\xcc"
        ser.write(b"STOP\n")
        tail = ser.read_until(b"STATUS=STOPPED\r\n")
        assert tail.endswith(b"STATUS=STOPPED\r\n")
        assert cmd(ser, "PING") == "OK PONG"
        stat = cmd(ser, "STAT?")
        assert " CMDERR=0 " in stat and " SENSOR=OK DEVID=0xE6 " in stat
        # no wait timed out; QEMU's RCC never reports HSE ready (HSI), nor a reset flag
        assert stat.endswith(" CLK=HSI SPITO=0 TXTO=0 REINIT=0 RESET=NONE"), stat


def test_plain_image_boots_and_reports_missing_sensor() -> None:
    make("fw")
    with qemu_serial(FW_ELF) as ser:
        idn = cmd(ser, "*IDN?")
        assert re.fullmatch(r"OK benchctl-fw,1\.0\.0,[^,]+,stm32f103-bluepill,DEVID=0x00", idn)
        assert cmd(ser, "STREAM 10") == "ERR 105 sensor missing (DEVID=0x00)"
        stat = cmd(ser, "STAT?")
        assert " SENSOR=MISSING DEVID=0x00 CLK=HSI " in stat  # MISO reads 0 (QEMU: no SPI device)
        assert cmd(ser, "PING") == "OK PONG"
        # RCC is not emulated: the clock fell back to HSI (8 MHz), so SPI = 8 MHz / 4
        assert cmd(ser, "SPI?") == "OK 2000000"


def test_images_fit_flash_and_ram() -> None:
    make("fw")
    for elf in (FW_ELF, QEMU_ELF):
        out = subprocess.run(
            ["arm-none-eabi-size", str(elf)], capture_output=True, text=True, check=True
        ).stdout
        text, data, bss = (int(v) for v in out.splitlines()[1].split()[:3])
        assert text + data <= 64 * 1024
        assert data + bss + 1536 < 6 * 1024  # static RAM + minimum stack below 6 KB
        syms = subprocess.run(
            ["arm-none-eabi-nm", str(elf)], capture_output=True, text=True, check=True
        ).stdout
        estack = next(
            int(line.split()[0], 16) for line in syms.splitlines() if line.endswith(" _estack")
        )
        assert estack <= 0x20002000


# ---- register-write trace of the plain image (QEMU logs its unimplemented devices) --------
# The golden lists below are derived from RM0008 register addresses, bit positions and GPIO
# mode encodings (hardware-facts.md section 2) and from what docs/firmware.md says the boot
# does, not recorded from the firmware. QEMU's unimplemented devices read 0, so every
# read-modify-write starts from 0 and every clock-ready wait times out (HSI fallback).
RCC_CR, RCC_CFGR, RCC_APB2ENR, RCC_CSR = 0x00, 0x04, 0x18, 0x24
RCC_CR_HSEON = 1 << 16
RCC_CSR_RMVF = 1 << 24
APB2ENR = (1 << 0) | (1 << 2) | (1 << 4) | (1 << 12) | (1 << 14)  # AFIO IOPA IOPC SPI1 USART1
GPIO_CRL, GPIO_CRH, GPIO_BSRR, GPIO_BRR = 0x00, 0x04, 0x10, 0x14
IWDG_KR, IWDG_PR, IWDG_RLR = 0x00, 0x04, 0x08
IWDG_START, IWDG_ACCESS, IWDG_RELOAD = 0xCCCC, 0x5555, 0xAAAA


def _gpio_mode(mode: int, cnf: int) -> int:
    """One CRL/CRH nibble: MODE[1:0] (00 input, 10 output 2 MHz, 11 output 50 MHz), CNF[1:0]."""
    return mode | cnf << 2


OUT_PP_50MHZ = _gpio_mode(0b11, 0b00)  # general-purpose push-pull
OUT_PP_2MHZ = _gpio_mode(0b10, 0b00)
AF_PP_50MHZ = _gpio_mode(0b11, 0b10)  # alternate-function push-pull
IN_PULL = _gpio_mode(0b00, 0b10)  # input with pull-up/-down (ODR selects)


def _iwdg_values() -> tuple[int, int]:
    """PR code and RLR for 2.0 s at the LSI's fastest 60 kHz with a /64 prescaler."""
    prescaler, f_lsi_max, t_min = 64, 60_000, 2.0
    pr = {4: 0, 8: 1, 16: 2, 32: 3, 64: 4, 128: 5, 256: 6}[prescaler]
    return pr, round(t_min * f_lsi_max / prescaler) - 1


#: SPI transactions at power-up with no sensor (DEVID 0x00): DEVID probe, standby, the 17
#: registers of the datasheet reset values (ORIENT_CONF is skipped: not an ADXL346), then
#: standby, data read, BW_RATE, DATA_FORMAT, Measure (docs/firmware.md, power-up).
BOOT_SPI_TRANSACTIONS = 1 + 1 + 17 + 5


def _golden_boot() -> list[tuple[str, int, int]]:
    pr, rlr = _iwdg_values()
    cs = 1 << 4
    crl = OUT_PP_50MHZ << 16 | AF_PP_50MHZ << 20 | IN_PULL << 24 | AF_PP_50MHZ << 28  # PA4..PA7
    crh = AF_PP_50MHZ << 4 | IN_PULL << 8  # PA9 TX, PA10 RX
    return [
        ("RCC", RCC_CSR, RCC_CSR_RMVF),  # reset flags read, then cleared
        ("IWDG", IWDG_KR, IWDG_START),
        ("IWDG", IWDG_KR, IWDG_ACCESS),
        ("IWDG", IWDG_PR, pr),
        ("IWDG", IWDG_RLR, rlr),
        ("IWDG", IWDG_KR, IWDG_RELOAD),
        ("RCC", RCC_CR, RCC_CR_HSEON),  # HSERDY never comes in QEMU: fall back to the HSI
        ("RCC", RCC_CFGR, 0),  # SW = HSI
        ("RCC", RCC_CR, 0),  # PLLON, HSEON off
        ("RCC", RCC_APB2ENR, APB2ENR),
        ("GPIOA", GPIO_BSRR, cs | 1 << 10),  # CS high and the RX pull-up before any mode
        ("GPIOA", GPIO_BRR, 1 << 6),  # MISO (PA6) pull-down
        ("GPIOA", GPIO_CRL, crl),
        ("GPIOA", GPIO_CRH, crh),
        ("GPIOC", GPIO_BRR, 1 << 13),  # LED on (active low) before PC13 becomes an output
        ("GPIOC", GPIO_CRH, OUT_PP_2MHZ << 20),
        # every SPI transaction framed by CS low (BRR) ... CS high (BSRR)
        *[("GPIOA", r, cs) for _ in range(BOOT_SPI_TRANSACTIONS) for r in (GPIO_BRR, GPIO_BSRR)],
        ("IWDG", IWDG_KR, IWDG_RELOAD),  # the main loop runs
    ]


def _usart_cr1() -> int:
    return (1 << 13) | (1 << 3) | (1 << 2) | (1 << 5)  # UE TE RE RXNEIE


def _spi_cr1(div: int) -> int:
    br = div.bit_length() - 2  # 2 -> 0 ... 256 -> 7
    # CPHA CPOL (mode 3), MSTR, BR, SPE, SSI, SSM (software NSS)
    return 1 << 0 | 1 << 1 | 1 << 2 | br << 3 | 1 << 6 | 1 << 8 | 1 << 9


USART1_BRR, USART1_CR1, SPI1_CR1 = 0x40013808, 0x4001380C, 0x40013000


def test_plain_image_register_trace(tmp_path: Path) -> None:
    make("fw")
    log = tmp_path / "unimp.log"
    with qemu_session(FW_ELF, log=log, monitor=True) as q:
        assert q.monitor is not None
        boot = q.unimp_writes()
        golden = _golden_boot()
        assert boot[: len(golden)] == golden
        # after boot and the PING handshake only watchdog refreshes
        assert set(boot[len(golden) :]) <= {("IWDG", IWDG_KR, IWDG_RELOAD)}
        # the emulated USART1 and SPI1 hold what RM0008 says for the HSI fallback (8 MHz):
        # BRR = round(8 MHz / 115200), SPI 2.25 MHz requested -> 8 MHz / 4
        assert q.monitor.read_word(USART1_BRR) == round(8e6 / 115200)
        assert q.monitor.read_word(USART1_CR1) == _usart_cr1()
        assert q.monitor.read_word(SPI1_CR1) == _spi_cr1(4)
        # a BAUD and an SPI change touch only USART1/SPI1 (no RCC/GPIO/AFIO write)
        n = len(q.unimp_writes())
        assert cmd(q.ser, "BAUD 57600") == f"OK {round(8e6 / 139)} BRR=0x{139:04X}"
        # the protocol's step 3 (docs/protocol.md, Baud switch): the host waits >= 20 ms before
        # its first line at the new rate; bytes that reach the device before it switched are
        # discarded with its line buffer (sent at once, "SPI 1000000" lost its head 1 in ~20)
        time.sleep(BAUD_SETTLE_S)
        q.ser.reset_input_buffer()
        assert cmd(q.ser, "SPI 1000000") == "OK 1000000"  # confirms the switch (socket://)
        assert cmd(q.ser, "SPI?") == "OK 1000000"
        assert q.monitor.read_word(USART1_BRR) == round(8e6 / 57600)
        assert q.monitor.read_word(SPI1_CR1) == _spi_cr1(8)
        assert cmd(q.ser, "SPI 31249").startswith("ERR 102 ")  # below 8 MHz / 256
        assert cmd(q.ser, "SPI 31250") == "OK 31250"
        assert q.monitor.read_word(SPI1_CR1) == _spi_cr1(256)
        change = q.unimp_writes()[n:]
        assert change and set(change) == {("IWDG", IWDG_KR, IWDG_RELOAD)}
        # a command that talks to the sensor: one CS-framed transaction
        n = len(q.unimp_writes())
        assert cmd(q.ser, "REG? 0x2C") == "OK 0x00"
        reg = [w for w in q.unimp_writes()[n:] if w[0] != "IWDG"]
        assert reg == [("GPIOA", GPIO_BRR, 1 << 4), ("GPIOA", GPIO_BSRR, 1 << 4)]


# ---- the QEMU build's SysTick ms counter starts 1 s before its 32-bit wrap ------------------
def test_qemu_ticks_and_baud_fallback_across_the_ms_wrap() -> None:
    ms_addr = elf_symbol(QEMU_ELF, "systick_ms")
    wraps_addr = elf_symbol(QEMU_ELF, "systick_wraps")
    start = 0xFFFFFFFF - 999  # BOARD_MS_START of the QEMU build (Makefile)
    with qemu_session(QEMU_ELF, monitor=True) as q:
        mon = q.monitor
        assert mon is not None

        def elapsed_ms() -> int:
            return (mon.read_word(wraps_addr) << 32 | mon.read_word(ms_addr)) - start

        t0 = int(cmd(q.ser, "STAT?").split()[2].removeprefix("TICKS="))
        assert mon.read_word(wraps_addr) == 0, "the session started after the wrap"
        assert cmd(q.ser, "BAUD 57600") == "OK 57600 BRR=0x04E2"
        switch_ms = elapsed_ms()
        deadline = time.monotonic() + 20
        while mon.read_word(wraps_addr) == 0:  # wait for the wrap, sending nothing
            assert time.monotonic() < deadline
            time.sleep(0.02)
        assert elapsed_ms() - switch_ms < 1900
        q.ser.write(b"PI")  # a partial line after the wrap, before the fallback is due
        while elapsed_ms() - switch_ms < 2100:
            assert time.monotonic() < deadline
            time.sleep(0.02)
        # the fallback came after 2 s (not at the wrap: "PI" was received before it, and
        # the fallback dropped it with the line; an early fallback would keep it: PING)
        q.ser.write(b"NG\n")
        assert q.ser.readline() == b"ERR 100 unknown command\r\n"
        stat = cmd(q.ser, "STAT?")
        assert " BAUDFB=1 " in stat, stat
        t1 = int(stat.split()[2].removeprefix("TICKS="))
        now_ms = elapsed_ms()
        assert t1 > t0
        assert abs(t1 / 1000 - now_ms) < 50  # TICKS = 64-bit us from (wraps, ms) since boot
        assert now_ms > 1000  # the counter did wrap (it started 1000 ms before)
