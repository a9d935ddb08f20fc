"""``benchctl calibrate`` against the firmware's host SIL on a pty: it measures the SIL's own
timing (its virtual MCU clock models the paper profile of configs/sil.yaml) through the
protocol, and flags what the profile model cannot represent instead of writing it silently.
Skips without the host C toolchain (fails with BENCHCTL_REQUIRE_TOOLS=1)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from cli_helpers import run_cli
from test_firmware_support import REPO, make, require, sil_process

from benchctl.bench import timing
from benchctl.campaign.validation import load_bench

pytestmark = pytest.mark.firmware


def _sil_bench(tmp_path: Path, link: Path, name: str = "sil.yaml") -> Path:
    bench = tmp_path / name
    text = (REPO / "configs" / "sil.yaml").read_text()
    bench.write_text(text.replace("/tmp/benchctl-sil.tty", str(link)))
    return bench


def test_calibrate_measures_the_sil_timing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    require("make", "cc")
    make("sil")
    with sil_process(tmp_path, "--fast") as link:
        bench = _sil_bench(tmp_path, link)
        out = tmp_path / "sil_cal.yaml"
        code, stdout, err = run_cli(
            ["calibrate", "--bench", str(bench), "--write", str(out), "--json",
             "--frames", "8000", "--spi-frames", "2000", "--clock-updates", "300"], capsys)
    assert code == 0, err
    doc = json.loads(stdout)
    assert doc["check_failures"] == [] and doc["flags"] == [], doc["flags"]
    q = {x["name"]: x for x in doc["quantities"]}
    assert q["tc: bit times per frame"]["value"] == pytest.approx(33.3, rel=1e-3)
    assert q["b2b: bit times per frame"]["value"] == pytest.approx(30.0, rel=1e-3)
    assert q["mcu.tc_idle_bits"]["value"] == pytest.approx(1.1, rel=1e-3)
    assert q["mcu.spi_overlaps_tx"]["value"] is True
    # the SPI read hides behind one byte under TC, two under B2B (USART data + shift register)
    assert q["tc: SPI time hidden behind TX"]["value"] == pytest.approx(1.0, abs=0.01)
    assert q["b2b: SPI time hidden behind TX"]["value"] == pytest.approx(2.0, abs=0.01)
    # 1 µs CS gap, within 3 σ (the sensor check, modelled now, no longer biases it)
    gap = q["mcu.spi_cs_gap_s"]
    assert abs(gap["value"] - 1e-6) <= 3 * gap["stderr"] and gap["stderr"] < 2e-8
    assert q["sensor.odr_clock_factor"]["value"] == pytest.approx(0.972, rel=1e-3)
    assert "relative to the MCU clock" in q["sensor.odr_clock_factor"]["note"]
    assert q["mcu.tick_hz"]["value"] == 1e6
    # --fast: the bytes reach the host far faster than the MCU's clock says, so the host
    # clock check is not made (and says why)
    host = q["MCU clock vs host clock (clock stream)"]
    assert host["value"] is None and "real time" in host["note"]
    sil = load_bench(REPO / "configs" / "sil.yaml").profile
    new = load_bench(out).profile
    for p in doc["points"]:
        # what the SIL does, predicted by configs/sil.yaml and by the written profile, in
        # both pacings (issue 23: 37.889 µs predicted for 32.50 µs measured under B2B)
        args = (p["baud"], p["spi_hz"], p["read_mode"], p["pacing"])
        slack = 1e-3 + 3 * p["stderr_s"] / p["period_s"]
        for profile in (sil, new):
            assert abs(timing.frame_period_s(profile.mcu, *args) / p["period_s"] - 1) <= slack, p
