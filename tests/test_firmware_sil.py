"""The host SIL build (benchctl-sil): tables against benchctl's Python tables, stream timing
against benchctl.bench.timing, the missing-sensor path, and the smoke campaign through
benchctl run."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import serial
import yaml
from test_firmware_support import REPO, cmd, make, require, sil_process, sil_serial

from benchctl.acquire.runfile import read_run
from benchctl.bench import adxl346, timing
from benchctl.bench.config import BenchConfig
from benchctl.bench.protocol import decode_frames

pytestmark = pytest.mark.firmware

SIL_BENCH = REPO / "configs" / "sil.yaml"


@pytest.fixture(autouse=True)
def _built() -> None:
    require("make", "gcc")
    make("sil")


def _profile():
    return BenchConfig.model_validate(yaml.safe_load(SIL_BENCH.read_text())).profile


def test_tables_agree_with_python(tmp_path: Path) -> None:
    with sil_serial(tmp_path) as ser:
        for code, text in adxl346.ODR_TEXT.items():
            assert cmd(ser, f"ODR {adxl346.RATE_CODES[code]!r}") == f"OK {text}"
            assert cmd(ser, "REG? 0x2C") == f"OK 0x{code:02X}"
        for hz in (281250, 300000, 562500, 1e6, 2.25e6, 3e6, 4.5e6, 5e6, 8e6, 36e6):
            assert cmd(ser, f"SPI {hz:.0f}") == f"OK {timing.achieved_spi_hz(hz):.0f}"
        assert cmd(ser, "SPI 281249").startswith("ERR 102 ")
        for baud in (1200, 9600, 19200, 57600, 102400, 103600, 105400, 230400, 921600, 4.5e6):
            brr = timing.usart_brr(baud)
            want = f"OK {round(72e6 / brr)} BRR=0x{brr:04X}"
            assert cmd(ser, f"BAUD {baud:.0f}") == want  # the pty ignores the line rate
        assert abs(timing.baud_error(4400000)) > 0.02  # BRR 16 -> 4.5 Mbaud: +2.3 %
        for bad in (1199, 4400000, 4500001):
            assert cmd(ser, f"BAUD {bad}").startswith("ERR 102 ")
        for rng in (2, 4, 8, 16):
            for full in (0, 1):
                assert cmd(ser, f"RANGE {rng}") == f"OK {rng}"
                assert cmd(ser, f"FULLRES {full}") == f"OK {full}"
                want = adxl346.data_format_value(rng, bool(full))
                assert cmd(ser, "REG? 0x31") == f"OK 0x{want:02X}"


def _end_fields(line: bytes) -> dict[str, str]:
    text = line.decode().strip()
    assert text.startswith("END "), text
    return dict(kv.split("=") for kv in text.split()[1:])


#: (baud, SPI Hz, read mode, pacing, frame format): both pacings with the SPI read hidden and
#: exposed (under B2B it hides behind two bytes: the issue-23 case is 921600 B2B PAIR at
#: 2.25 MHz, 32.50 µs, once predicted 37.89), both read and frame formats, and the slow SPI
#: clock where the periodic sensor check is exposed too.
RATE_GRID = [
    (115200, 2.25e6, "pair", "tc", "paper"),
    (57600, 2.25e6, "burst", "tc", "paper"),
    (921600, 2.25e6, "pair", "tc", "paper"),
    (103600, 2.25e6, "burst", "b2b", "paper"),
    (921600, 2.25e6, "pair", "b2b", "paper"),
    (921600, 562500, "pair", "b2b", "paper"),
    (460800, 281250, "burst", "b2b", "checked"),
    (921600, 281250, "pair", "tc", "checked"),
]


def test_stream_rate_matches_profile_in_every_mode(tmp_path: Path) -> None:
    """configs/sil.yaml predicts the SIL's END frame rate within 0.5 % (issue 23: in every
    pacing mode); measured here within 0.05 % over 6000 frames."""
    n = 6000
    worst = 0.0
    with sil_serial(tmp_path, "--fast") as ser:
        assert cmd(ser, "ODR 3200") == "OK 3200"
        for baud, spi, read_mode, pacing, fmt in RATE_GRID:
            pred = timing.predict(_profile(), 3200, baud, spi, read_mode, pacing, fmt)  # type: ignore[arg-type]
            assert cmd(ser, f"SPI {spi:.0f}") == f"OK {pred.achieved_spi_hz:.0f}"
            cmd(ser, f"READMODE {read_mode.upper()}")
            cmd(ser, f"PACING {pacing.upper()}")
            cmd(ser, f"FRAME {fmt.upper()}")
            assert cmd(ser, f"BAUD {baud}").startswith(f"OK {round(pred.achieved_baud)} ")
            assert cmd(ser, "PING") == "OK PONG"
            assert cmd(ser, f"STREAM {n}") == f"OK STREAM {n}"
            raw = ser.read(pred.frame_bytes * n)
            end = _end_fields(ser.readline())
            assert len(raw) == pred.frame_bytes * n
            assert end["FRAMES"] == str(n) and end["STATUS"] == "DONE"
            rate = n * int(end["TICKHZ"]) / int(end["TICKS"])
            # B2B's first frame is shorter (the TX pipeline fills), and each stream holds a
            # whole number of sensor checks: both are far inside the 0.5 %
            assert rate == pytest.approx(pred.frame_rate_hz, rel=5e-3), (baud, spi, pacing)
            worst = max(worst, abs(rate / pred.frame_rate_hz - 1))
            assert cmd(ser, "BAUD 115200").startswith("OK 115200 ")
            assert cmd(ser, "PING") == "OK PONG"
    assert worst < 5e-4


def test_stream_values_decode(tmp_path: Path) -> None:
    with sil_serial(tmp_path, "--fast") as ser:
        cmd(ser, "AXIS Z")
        cmd(ser, "READMODE BURST")
        assert cmd(ser, "STREAM 2000") == "OK STREAM 2000"
        raw = ser.read(6000)
        _end_fields(ser.readline())
    res = decode_frames(raw)
    assert len(res.samples) == 2000
    z_g = res.samples.astype(float) / adxl346.FULL_RES_LSB_PER_G
    assert np.mean(z_g) == pytest.approx(1.0, abs=0.01)


def test_missing_sensor(tmp_path: Path) -> None:
    with sil_serial(tmp_path, "--no-sensor") as ser:
        assert cmd(ser, "*IDN?").endswith(",host-sil,DEVID=0x00")
        assert cmd(ser, "STREAM 10") == "ERR 105 sensor missing (DEVID=0x00)"
        assert " SENSOR=MISSING DEVID=0x00" in cmd(ser, "STAT?")
        assert cmd(ser, "PING") == "OK PONG"


@pytest.mark.slow
def test_baud_fallback_after_2_s(tmp_path: Path) -> None:
    import time

    with sil_serial(tmp_path) as ser:
        assert cmd(ser, "BAUD 57600") == "OK 57600 BRR=0x04E2"
        time.sleep(2.4)  # no command at the new rate
        assert " BAUDFB=1 " in cmd(ser, "STAT?")
        assert " BAUD=115200 " in cmd(ser, "CONF?")


@pytest.mark.slow
def test_smoke_campaign_runs_on_sil(tmp_path: Path) -> None:
    campaign = REPO / "campaigns" / "smoke.yaml"
    assert campaign.is_file(), f"{campaign} is part of the repository"
    with sil_process(tmp_path) as link:
        bench = yaml.safe_load(SIL_BENCH.read_text())
        bench["port"]["url"] = str(link)
        bench_file = tmp_path / "sil.yaml"
        bench_file.write_text(yaml.safe_dump(bench))
        out = tmp_path / "out"
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "benchctl",
                "run",
                str(campaign),
                "--bench",
                str(bench_file),
                "--out",
                str(out),
                "--retries",
                "0",
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    summary = json.loads((out / "smoke" / "latest" / "summary.json").read_text())
    assert summary["status"] == "complete"
    assert [r["status"] for r in summary["runs"]] == ["complete"] * len(summary["runs"])
    assert all(r["sync_losses"] == 0 for r in summary["runs"])
    files = sorted((out / "smoke" / "latest" / "runs").glob("*.h5"))
    assert len(files) == len(summary["runs"])
    for f in files:
        run = read_run(f)
        assert run.identity["board"] == "host-sil"
        # the firmware's END line (MCU ticks) against the planner's prediction for the profile
        assert run.device["mcu_frame_rate_hz"] == pytest.approx(
            run.prediction["frame_rate_hz"], rel=1e-3
        )


def test_client_can_close_and_reopen_mid_stream(tmp_path: Path) -> None:
    with sil_process(tmp_path) as link:
        ser = serial.Serial(str(link), 115200, timeout=2.0)
        assert cmd(ser, "STREAM 0") == "OK STREAM 0"
        assert ser.read(30)[:1] == b"\xcc"
        ser.close()  # the board keeps streaming into the void, like a real UART
        ser = serial.Serial(str(link), 115200, timeout=2.0)
        try:
            ser.write(b"STOP\n")
            tail = ser.read_until(b"STATUS=STOPPED\r\n")
            assert tail.endswith(b"STATUS=STOPPED\r\n")
            assert cmd(ser, "PING") == "OK PONG"
        finally:
            ser.close()
