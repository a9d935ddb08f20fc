"""The calibrate clock factor is relative to the MCU's clock; the host's clock checks it
(issue 23 item 6). The host-rate bound is shown by Monte Carlo on a latency model of our own
(not the code under test), and end to end on the SIL running in real time with its MCU clock
0.5 % fast (``--mcu-ppm 5000``), which moves the factor from 1.0137 to 1.0137 / 1.005."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import run_cli
from test_firmware_support import REPO, make, require, sil_process

from benchctl.analysis.calibration.clock import compare_clocks, host_frame_rate

#: Seeds of the Monte Carlo: 0 failures in 1000 puts the rate of a bound that does not
#: cover the error below 0.3 % (95 % one-sided, rule of three).
SEEDS = 1000


def _host_reads(rng: np.random.Generator, rate_bps: float, duration_s: float,
                poll_s: float = 0.05, latency_s: float = 0.016) -> tuple[np.ndarray, np.ndarray]:
    """A host reading a stream of ``rate_bps`` bytes/s: a read returns every ~poll_s (±2 ms
    scheduling jitter) with what has arrived, and what arrives lags the line by a random
    0..latency_s (a USB adapter's latency timer). Returns (read times s, bytes so far)."""
    n = int(duration_s / poll_s)
    t = np.arange(1, n + 1) * poll_s + rng.uniform(0, 0.002, n) + 0.3
    lag = rng.uniform(0, latency_s, n)
    b = np.maximum.accumulate(np.floor(rate_bps * np.maximum(t - 0.3 - lag, 0)))
    return t, b.astype(np.int64)


def test_host_rate_bound_covers_its_error_and_sees_half_a_percent() -> None:
    rng = np.random.default_rng(2023)
    frames_hz = 3459.46  # 115200 baud, TC, paper frames
    misses = flagged_good = missed_skew = 0
    bounds = []
    for _ in range(SEEDS):
        t, b = _host_reads(rng, 3 * frames_hz, 12.0)  # the default clock stream, 12 s
        hr = host_frame_rate(t, b, 3)
        assert hr.observable and hr.frame_rate_hz is not None and hr.bound_rel is not None
        bounds.append(hr.bound_rel)
        misses += abs(hr.frame_rate_hz / frames_hz - 1) > hr.bound_rel
        # the MCU's own counters: exact here (its clock right) ...
        flagged_good += compare_clocks(hr, frames_hz).disagree
        # ... or 0.5 % fast: its END counters show a rate 0.5 % low
        missed_skew += not compare_clocks(hr, frames_hz / 1.005).disagree
    assert misses == 0 and flagged_good == 0 and missed_skew == 0
    assert 1e-4 < float(np.median(bounds)) < 2.5e-3  # ≈ 16 ms / 12 s + 1e-4


def test_host_timing_not_used_when_not_real_time() -> None:
    t = np.linspace(0, 0.01, 50)  # a whole 12 s stream arriving in 10 ms
    b = np.linspace(0, 3 * 41500, 50).astype(np.int64)
    cmp = compare_clocks(host_frame_rate(t, b, 3), 3459.46)
    assert not cmp.checked and not cmp.disagree and "real time" in cmp.reason
    short = compare_clocks(host_frame_rate(t[:3], b[:3], 3), 3459.46)
    assert not short.checked


#: A quick real-time calibration: the clock stream at 100 Hz / 921600 baud (277 frames per
#: update, 300 updates = 3 s); the other streams short.
QUICK = ["--frames", "1200", "--spi-frames", "400", "--clock-odr", "100", "--clock-baud",
         "921600", "--clock-updates", "300", "--json"]


def _calibrate(tmp_path: Path, capsys: pytest.CaptureFixture[str], *sil_args: str) -> dict:
    with sil_process(tmp_path, "--odr-factor", "1.0137", *sil_args) as link:
        bench = tmp_path / "sil.yaml"
        bench.write_text((REPO / "configs" / "sil.yaml").read_text()
                         .replace("/tmp/benchctl-sil.tty", str(link)))
        code, out, err = run_cli(["calibrate", "--bench", str(bench), *QUICK], capsys)
    assert code == 0, err
    return json.loads(out)


def _q(doc: dict, name: str) -> dict:
    return next(q for q in doc["quantities"] if q["name"] == name)


@pytest.mark.slow
@pytest.mark.firmware
def test_calibrate_checks_the_mcu_clock_against_the_host(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    require("make", "cc")
    make("sil")
    skewed = _calibrate(tmp_path, capsys, "--mcu-ppm", "5000")
    factor = _q(skewed, "sensor.odr_clock_factor")
    # relative to the MCU clock, and said so
    assert abs(factor["value"] - 1.0137 / 1.005) <= 3 * factor["stderr"] + 1e-4
    assert "relative to the MCU clock" in factor["note"]
    host = skewed["host_clock"]
    assert host["checked"] and host["disagree"]
    assert host["difference"] == pytest.approx(0.005, abs=host["bound"])
    assert any(f.startswith("MCU clock vs host clock") and "runs +0." in f
               for f in skewed["flags"]), skewed["flags"]
    (tmp_path / "right").mkdir()
    right = _calibrate(tmp_path / "right", capsys)
    host = right["host_clock"]
    assert host["checked"] and not host["disagree"] and abs(host["difference"]) <= host["bound"]
    assert _q(right, "sensor.odr_clock_factor")["value"] == pytest.approx(1.0137, rel=2e-4)
    assert not any("MCU clock" in f for f in right["flags"]), right["flags"]
