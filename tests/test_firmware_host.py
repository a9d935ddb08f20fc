"""The firmware's host-compiled C tests, a mutation check of the core, and the bounded fuzz
runs of the parser and of the stream path (make targets)."""

from __future__ import annotations

import re
import subprocess
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest
from test_firmware_support import FIRMWARE, require

pytestmark = pytest.mark.firmware


def test_host_unit_tests_pass() -> None:
    require("make", "gcc")
    proc = subprocess.run(
        ["make", "-C", str(FIRMWARE), "host-test"], capture_output=True, text=True, timeout=300
    )
    runs = re.findall(r"(\d+) passed, (\d+) failed", proc.stdout)
    assert len(runs) == 2, proc.stdout + proc.stderr  # test_core, then test_board
    (core, core_failed), (board, board_failed) = [(int(p), int(f)) for p, f in runs]
    assert core_failed == 0 and board_failed == 0, proc.stdout
    assert core >= 850 and board >= 100
    assert proc.returncode == 0


#: (name, source file, code removed or replaced, replacement, test_core filter): each mutant
#: must make the host tests selected by the filter fail. The first two are the survivors of
#: the review's mutation run (issue 12); the others guard this round's fixes.
MUTANTS = [
    (
        "no TC wait before the BRR write",
        "core/fw.c",
        "    if (!fw->port->tx_wait(fw->port->ctx, FW_PACING_TC)) fw->txto++;\n",
        "",
        "baud",
    ),
    (
        "no input discard (line, ring) at the baud switch",
        "core/fw.c",
        "    discard_input(fw); /* bytes received at the old rate after BAUD: dropped */\n",
        "",
        "baud",
    ),
    (
        "no input discard at the baud fallback",
        "core/fw.c",
        "            discard_input(fw); "
        "/* a partial line received at the wrong rate is dropped */\n",
        "",
        "baud",
    ),
    ("no line reset in the discard", "core/fw.c", "    fw_line_reset(&fw->line);\n}", "}", "baud"),
    (
        "no ring flush in the discard",
        "core/fw.c",
        "    if (fw->port->rx_flush) fw->port->rx_flush(fw->port->ctx);\n",
        "",
        "baud",
    ),
    (
        "no re-initialisation when DEVID comes back",
        "core/fw.c",
        "        sensor_init(fw);\n        fw->reinit++;\n    }\n    fw->sensor_ok = (uint8_t)ok;",
        "    }\n    fw->sensor_ok = (uint8_t)ok;",
        "sensor_reinit",
    ),
    (
        "mid-stream check of DEVID only",
        "core/fw.c",
        "    return sensor_config_ok(fw);\n}\n\nstatic void stream_start",
        "    return 1;\n}\n\nstatic void stream_start",
        "sensor_reinit",
    ),
    (
        "TX wait status ignored in a stream",
        "core/fw.c",
        "    if (fw->port->tx_wait(fw->port->ctx, (fw_pacing_t)fw->pacing)) return 1;",
        "    fw->port->tx_wait(fw->port->ctx, (fw_pacing_t)fw->pacing); return 1;",
        "timeouts",
    ),
    (
        "SPI status ignored by the driver",
        "core/adxl346.c",
        "    if (a->bus.xfer(a->bus.ctx, tx, rx, n)) return;",
        "    a->bus.xfer(a->bus.ctx, tx, rx, n); return;",
        "timeouts",
    ),
    (
        "checked frame CRC over the data bytes only (SEQ not covered)",
        "core/fw_tables.c",
        "    out[4] = fw_crc8(out + 1, 3);",
        "    out[4] = fw_crc8(out + 2, 2);",
        "frame",
    ),
    (
        "checked frame SEQ not restarted per stream",
        "core/fw.c",
        "        fw_frame_encode_checked(fw->frame, (uint8_t)fw->stream_sent, fw->sample);",
        "        fw_frame_encode_checked(fw->frame, (uint8_t)fw->frames_total, fw->sample);",
        "frame",
    ),
    # issue 23: the mid-stream check compares every register, bounded in time
    (
        "BW_RATE compare dropped",
        "core/fw.c",
        "    return ((bw ^ fw->exp_bw_rate) & FW_BW_RATE_MASK) == 0 &&\n           ((pc",
        "    (void)bw;\n    return ((pc",
        "sensor_check_registers",
    ),
    (
        "POWER_CTL compare dropped",
        "core/fw.c",
        "           ((pc ^ fw->exp_power_ctl) & FW_POWER_CTL_MASK) == 0 &&\n",
        "",
        "sensor_check_registers",
    ),
    (
        "DATA_FORMAT compare dropped",
        "core/fw.c",
        " &&\n           ((df ^ fw->exp_data_format) & FW_DATA_FORMAT_MASK) == 0;",
        "; (void)df;",
        "sensor_check_registers",
    ),
    (
        "no sensor check before the first frame",
        "core/fw.c",
        "    if (!stream_sensor_check(fw)) {\n        fw->stream_error = 1;",
        "    if (0) {\n        fw->stream_error = 1;",
        "sensor_check_window",
    ),
    (
        "check due by elapsed time only (no look-ahead of one slot)",
        "core/fw.c",
        "    if (t - fw->t_check + slot < limit) return 0;",
        "    if (t - fw->t_check < limit) return 0;",
        "sensor_check_window",
    ),
    (
        "*IDN? probes without re-initialising a sensor that came back",
        "core/fw.c",
        "        sensor_probe(fw);\n        reply_idn(fw);",
        "        fw->sensor_ok = (uint8_t)adxl_probe(&fw->adxl);\n        reply_idn(fw);",
        "idn_lost_and_back",
    ),
    (
        "32-bit deadline compare in the baud fallback",
        "core/fw.c",
        "            now(fw) - fw->baud_switch_tick >= (uint64_t)BAUD_CONFIRM_S * fw->port->"
        "tick_hz) {",
        "            (uint32_t)now(fw) >= (uint32_t)(fw->baud_switch_tick + (uint64_t)"
        "BAUD_CONFIRM_S * fw->port->tick_hz)) {",
        "baud_fallback_past_2p32_us",
    ),
    (
        "overrun not attached to the next byte",
        "core/ring.c",
        "    if (r->loss_pending) r->lost[slot >> 3] |= bit;",
        "    if (0) r->lost[slot >> 3] |= bit;",
        "rx_overrun",
    ),
    (
        "a lost line executed",
        "core/fw_line.c",
        "        if (l->lost) return FW_LINE_LOST;\n",
        "",
        "rx_overrun",
    ),
    (
        "writes to read-only registers accepted",
        "core/adxl346.c",
        "    return reg != 0x39 && reg != 0x3A && reg != 0x3C;",
        "    return 1;",
        "register",
    ),
]


#: Mutants of the board layer (board/stm32f103/board.c), killed by tests/test_board.c on its
#: register model (issue 23: these survived the QEMU tests, which model neither TC, BSY nor
#: RCC_CSR nor DBGMCU).
BOARD_MUTANTS = [
    (
        "reset cause: PIN before POR",
        "board/stm32f103/board.c",
        '    if (csr & RCC_CSR_PORRSTF) return "POR";\n'
        '    if (csr & RCC_CSR_PINRSTF) return "PIN";',
        '    if (csr & RCC_CSR_PINRSTF) return "PIN";\n'
        '    if (csr & RCC_CSR_PORRSTF) return "POR";',
        "",
    ),
    (
        "reset cause: watchdog after the software reset",
        "board/stm32f103/board.c",
        '    if (csr & RCC_CSR_IWDGRSTF) return "IWDG";\n    if (csr & RCC_CSR_WWDGRSTF) return '
        '"WWDG";\n    if (csr & RCC_CSR_SFTRSTF) return "SW";',
        '    if (csr & RCC_CSR_SFTRSTF) return "SW";\n    if (csr & RCC_CSR_IWDGRSTF) return '
        '"IWDG";\n    if (csr & RCC_CSR_WWDGRSTF) return "WWDG";',
        "",
    ),
    (
        "no TC wait in the hardware set_brr",
        "board/stm32f103/board.c",
        "    int ok = board_wait(&USART1_SR, USART_SR_TC, USART_SR_TC, BOARD_TX_WAIT_MS);\n"
        "    USART1_BRR = brr;",
        "    int ok = 1;\n    USART1_BRR = brr;",
        "",
    ),
    (
        "no BSY wait before CS goes high",
        "board/stm32f103/board.c",
        "    if (!board_wait(&SPI1_SR, SPI_SR_BSY, 0, BOARD_SPI_WAIT_MS)) ok = 0;\n",
        "",
        "",
    ),
    (
        "no DBG_IWDG_STOP",
        "board/stm32f103/board.c",
        "    DBGMCU_CR |= DBGMCU_CR_DBG_IWDG_STOP;",
        "    (void)0;",
        "",
    ),
    (
        "overrun not marked by the receive interrupt",
        "board/stm32f103/board.c",
        "        if (sr & USART_SR_ORE) ring_note_loss(&board_rx);",
        "",
        "",
    ),
]


@dataclass(frozen=True)
class Suite:
    """A host test program: its sources (relative to firmware/), compile and link flags."""

    sources: tuple[str, ...]
    cflags: tuple[str, ...] = ()
    ldflags: tuple[str, ...] = ()

    def compile(self, src: Path, obj: Path) -> subprocess.Popen[bytes]:
        return subprocess.Popen(["gcc", *_CFLAGS, *self.cflags, "-c", str(src), "-o", str(obj)],
                                cwd=FIRMWARE)


CORE = Suite(("tests/test_core.c", "core/fw.c", "core/fw_tables.c", "core/fw_num.c",
              "core/fw_line.c", "core/ring.c", "core/adxl346.c", "core/uart_model.c",
              "fake/fake_adxl346.c", "host/vboard.c"))
BOARD = Suite(("tests/test_board.c", "board/stm32f103/board.c", "core/ring.c",
               "core/fw_tables.c"),
              ("-D_POSIX_C_SOURCE=200809L", "-Iboard/stm32f103", "-include",
               "tests/board_model.h"), ("-pthread",))
_CFLAGS = ["-std=c99", "-O1", "-Icore", "-Ifake", "-Ihost", "-Itests"]


def _kills(suite: Suite, args: tuple[int, tuple[str, str, str, str, str]],
           objs: dict[str, Path], tmp: Path) -> bool:
    """Build one mutant (only its file recompiled) and run its host tests: True if they fail."""
    i, (name, path, old, new, selector) = args
    text = (FIRMWARE / path).read_text(encoding="utf-8")
    assert text.count(old) == 1, f"mutant {name!r}: the code to mutate is not unique/present"
    src = tmp / f"m{i}_{Path(path).name}"
    src.write_text(text.replace(old, new), encoding="utf-8")
    obj = src.with_suffix(".o")
    assert suite.compile(src, obj).wait(timeout=120) == 0, name
    exe = tmp / f"m{i}"
    parts = [str(obj if p == path else objs[p]) for p in suite.sources]
    subprocess.run(["gcc", *parts, *suite.ldflags, "-o", str(exe)], check=True, timeout=120)
    proc = subprocess.run([str(exe), *([selector] if selector else [])], capture_output=True,
                          timeout=120)
    return proc.returncode != 0


def _survivors(suite: Suite, mutants: list[tuple[str, str, str, str, str]], tmp: Path
               ) -> list[str]:
    objs = {p: tmp / (p.replace("/", "_") + ".o") for p in suite.sources}
    builds = [suite.compile(FIRMWARE / p, o) for p, o in objs.items()]
    assert all(b.wait(timeout=120) == 0 for b in builds)
    # the unmutated program passes: a mutant is killed by a test, not by a broken build
    exe = tmp / "unmutated"
    subprocess.run(["gcc", *map(str, objs.values()), *suite.ldflags, "-o", str(exe)],
                   check=True, timeout=120)
    assert subprocess.run([str(exe)], capture_output=True, timeout=300).returncode == 0
    with ThreadPoolExecutor(max_workers=2) as pool:
        killed = list(pool.map(lambda m: _kills(suite, m, objs, tmp), enumerate(mutants)))
    return [m[0] for m, k in zip(mutants, killed, strict=True) if not k]


def test_host_tests_kill_the_core_mutants(tmp_path: Path) -> None:
    """Each mutant of the core (no sanitizers, -O1) makes its selected host tests fail."""
    require("gcc")
    survivors = _survivors(CORE, MUTANTS, tmp_path)
    assert not survivors, f"mutants not killed: {survivors}"


def test_board_test_kills_the_board_mutants(tmp_path: Path) -> None:
    """Each mutant of the board layer makes tests/test_board.c fail on its register model."""
    require("gcc")
    survivors = _survivors(BOARD, BOARD_MUTANTS, tmp_path)
    assert not survivors, f"mutants not killed: {survivors}"


@pytest.mark.slow
def test_fuzz_parser_and_stream_bounded() -> None:
    require("make", "clang")
    proc = subprocess.run(
        ["make", "-j2", "-C", str(FIRMWARE), "fuzz", "FUZZ_SECONDS=5"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-3000:]
    assert "ERROR: AddressSanitizer" not in out and "runtime error" not in out
    runs = [int(n) for n in re.findall(r"stat::number_of_executed_units:\s+(\d+)", out)]
    assert len(runs) == 2, out[-3000:]
    assert runs[0] > 1000 and runs[1] > 300  # parser, stream (a stream script runs many steps)
    # each corpus lives under firmware/build and keeps what the run found for the next run
    for target, before in re.findall(r"fuzz: (\w+) corpus (\d+) files", out):
        corpus = FIRMWARE / "build" / "fuzz" / f"{target}.corpus"
        assert len(list(corpus.iterdir())) >= max(int(before), 1), target
