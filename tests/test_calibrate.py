"""``benchctl calibrate`` on the simulator: recovers the configured profile (the paper profile
and one with other values), writes a bench config that validates and predicts what was
measured, flags what it cannot resolve, and exits 2/3 on bad input / unavailable benches."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import pytest
import yaml
from cli_helpers import run_cli

from benchctl.bench import locking, timing
from benchctl.campaign.validation import load_bench
from benchctl.sim.testing import reset_devices

REPO = Path(__file__).resolve().parents[1]
SIM = REPO / "configs" / "sim.yaml"
#: Fewer frames than the defaults keep the suite fast; quantisation stays ≪ 0.1 %.
FAST = ["--frames", "8000", "--spi-frames", "2000", "--clock-updates", "200"]


def calibrate(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, dict[str, Any]]:
    code, out, err = run_cli(["calibrate", *args, "--json", *FAST], capsys)
    assert "expected ≈" in err
    return code, (json.loads(out) if out.strip() else {})


def quantity(doc: dict[str, Any], name: str) -> dict[str, Any]:
    return next(q for q in doc["quantities"] if q["name"] == name)


def board_configs(tmp_path: Path, label: str, **mcu: Any) -> tuple[Path, Path]:
    """A sim board whose profile has ``mcu`` (and sensor) overrides, and the bench config a
    user would have for it: the paper profile, pointing at that board."""
    data = yaml.safe_load(SIM.read_text())
    factor = mcu.pop("odr_clock_factor", None)
    data["profile"]["mcu"].update(mcu)
    if factor is not None:
        data["profile"]["sensor"]["odr_clock_factor"] = factor
    url = f"sim://{label}?config={{config_dir}}/board.yaml"
    data["port"]["url"] = url
    board = tmp_path / "board.yaml"
    board.write_text(yaml.safe_dump(data, sort_keys=False))
    text = SIM.read_text().replace('url: "sim://"', f'url: "{url}"')
    bench = tmp_path / "bench.yaml"
    bench.write_text(text)
    return board, bench


def assert_predicts_points(path: Path, doc: dict[str, Any], rel: float) -> None:
    """The written config's profile predicts every fitted point's measured frame period within
    ``rel`` plus 3 of the point's standard errors."""
    profile = load_bench(path).profile
    for p in doc["points"]:
        if p["role"] == "check":
            continue
        pred = timing.frame_period_s(profile.mcu, p["baud"], p["spi_hz"], p["read_mode"],
                                     p["pacing"])
        assert abs(pred / p["period_s"] - 1) <= rel + 3 * p["stderr_s"] / p["period_s"], p


def test_recovers_the_sim_profile(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    reset_devices()
    out = tmp_path / "sim_cal.yaml"
    code, doc = calibrate(["--bench", str(SIM), "--write", str(out)], capsys)
    assert code == 0 and doc["written"] == str(out)
    bits = {p: quantity(doc, f"{p}: bit times per frame")["value"] for p in ("tc", "b2b")}
    assert bits["tc"] == pytest.approx(33.3, rel=1e-3)
    assert bits["b2b"] == pytest.approx(30.0, rel=1e-3)
    assert quantity(doc, "mcu.tc_idle_bits")["value"] == pytest.approx(1.1, rel=1e-3)
    assert quantity(doc, "mcu.b2b_idle_bits")["value"] == pytest.approx(0.0, abs=1e-3)
    assert quantity(doc, "mcu.spi_overlaps_tx")["value"] is True
    # the gap within 3 of its stated σ: each stream holds a whole number of sensor checks, an
    # uncertainty of every slow-SPI period (the simulator spreads the check evenly)
    gap = quantity(doc, "mcu.spi_cs_gap_s")
    assert abs(gap["value"] - 1e-6) <= 3 * gap["stderr"] and gap["stderr"] < 1e-8
    assert quantity(doc, "sensor.odr_clock_factor")["value"] == pytest.approx(0.972, rel=1e-3)
    assert doc["flags"] == [] and doc["check_failures"] == []
    code, text, _ = run_cli(["validate", str(out)], capsys)
    assert code == 0 and "bench config" in text
    assert_predicts_points(out, doc, 1e-4)
    checks = [p for p in doc["points"] if p["role"] == "check"]
    assert checks and all(abs(p["residual"]) < 3 * p["stderr_s"] / p["period_s"] + 1e-5
                          for p in checks)
    written = out.read_text()
    assert "measured by `benchctl calibrate`" in written and "coupling:" in written
    # everything outside profile: is the input, byte for byte
    assert written.split("simulator:", 1)[1] == SIM.read_text().split("simulator:", 1)[1]


def test_recovers_a_sim_with_other_values(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    truth = {"tc_idle_bits": 0.6, "b2b_idle_bits": 0.2, "spi_cs_gap_s": 3e-6,
             "odr_clock_factor": 0.981}
    _, bench = board_configs(tmp_path, f"alt{id(tmp_path)}", spi_overlaps_tx=False, **truth)
    out = tmp_path / "out" / "alt_cal.yaml"  # another folder: {config_dir} is re-anchored
    code, doc = calibrate(["--bench", str(bench), "--write", str(out)], capsys)
    assert code == 0, doc.get("flags")
    assert quantity(doc, "mcu.spi_overlaps_tx")["value"] is False
    names = {"tc_idle_bits": "mcu.tc_idle_bits", "b2b_idle_bits": "mcu.b2b_idle_bits",
             "spi_cs_gap_s": "mcu.spi_cs_gap_s", "odr_clock_factor": "sensor.odr_clock_factor"}
    for key, want in truth.items():
        q = quantity(doc, names[key])
        assert q["written"] and q["flag"] is None
        assert abs(q["value"] - want) <= 3 * q["stderr"] + 1e-12, (key, q)  # stated 1 σ
        assert q["value"] == pytest.approx(want, rel=5e-3)
    assert quantity(doc, "tc: bit times per frame")["value"] == pytest.approx(31.8, rel=1e-3)
    loaded = load_bench(out)
    assert loaded.profile.mcu.spi_overlaps_tx is False
    assert "{config_dir}/.." in loaded.port.url
    assert_predicts_points(out, doc, 1e-4)
    # the written config reaches the same board and predicts a fresh measurement
    pred = timing.predict(loaded.profile, 3200, 921600, 2.25e6, "pair", "tc")
    check = next(p for p in doc["points"] if p["role"] == "check" and p["pacing"] == "tc")
    assert 1 / check["period_s"] == pytest.approx(pred.frame_rate_hz, rel=1e-4)


def test_hsi_clock_is_flagged_and_nothing_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, bench = board_configs(tmp_path, f"hsi{id(tmp_path)}", usart_clock_hz=8e6,
                             spi_clock_source_hz=8e6)
    out = tmp_path / "never.yaml"
    code, doc = calibrate(["--bench", str(bench), "--write", str(out)], capsys)
    assert code == 3 and not out.exists() and doc["written"] is None
    assert "BAUD=115942" in doc["problem"]
    assert all(not q["written"] for q in doc["quantities"])


def test_unresolved_clock_factor_is_flagged_and_kept(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, bench = board_configs(tmp_path, f"fast{id(tmp_path)}", odr_clock_factor=0.99)
    out = tmp_path / "cal.yaml"
    code, doc = calibrate(["--bench", str(bench), "--write", str(out), "--clock-odr", "400"],
                          capsys)
    assert code == 0
    q = quantity(doc, "sensor.odr_clock_factor")
    assert not q["written"] and "frames per update" in q["flag"]
    assert any("odr_clock_factor" in f for f in doc["flags"])
    assert load_bench(out).profile.sensor.odr_clock_factor == 0.972  # old value kept
    assert "NOT MEASURED" in out.read_text()


def test_table_output_and_plan(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run_cli(["calibrate", "--bench", str(SIM), "--plan"], capsys)
    assert code == 0 and out == "" and "expected ≈" in err and "clock tc" in err
    reset_devices()
    code, out, _ = run_cli(["calibrate", "--bench", str(SIM), *FAST], capsys)
    assert code == 0
    for text in ("mcu.tc_idle_bits", "old profile", "difference", "± 1σ", "frame periods"):
        assert text in out


@pytest.mark.parametrize(
    "args",
    [["--bauds", "115200,230400,100"], ["--bauds", "115200,115200,230400"],
     ["--frames", "10"], ["--axis", "w"], ["--pacings", "tx"], ["--clock-odr", "7"]],
)
def test_bad_input_exits_2(args: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_cli(["calibrate", "--bench", str(SIM), *args], capsys)
    assert code == 2, err


def test_missing_config_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, _ = run_cli(["calibrate", "--bench", str(tmp_path / "nope.yaml")], capsys)
    assert code == 2


def test_unavailable_or_locked_bench_exits_3(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bench = tmp_path / "gone.yaml"
    bench.write_text(SIM.read_text().replace('url: "sim://"', f'url: "{tmp_path}/no-tty"'))
    code, _, err = run_cli(["calibrate", "--bench", str(bench)], capsys)
    assert code == 3 and "no-tty" in err
    failing = tmp_path / "failing.yaml"  # the sensor stops answering mid-calibration
    url = f"sim://fail{id(tmp_path)}?fault.sensor_fail_at=2"
    failing.write_text(SIM.read_text().replace('url: "sim://"', f'url: "{url}"'))
    code, _, err = run_cli(["calibrate", "--bench", str(failing), "--write",
                            str(tmp_path / "x.yaml")], capsys)
    assert code == 3 and "sensor missing" in err and not (tmp_path / "x.yaml").exists()
    with locking.acquire("sim://", "other"):
        code, _, err = run_cli(["calibrate", "--bench", str(SIM)], capsys)
    assert code == 3 and "locked" in err


def test_idle_bits_are_fitted_not_byte_bits() -> None:
    """byte_bits and the idle bits are not separable: byte_bits stays, idle absorbs it."""
    from benchctl.analysis.calibration.summary import summarise
    from benchctl.analysis.calibration.timing import PeriodPoint, fit_timing
    from benchctl.bench.config import McuProfile, Profile

    truth = McuProfile(byte_bits=10.0, tc_idle_bits=0.5, spi_cs_gap_s=2e-6)
    pts = []
    for baud, spi, mode, role in [(115200, 4.5e6, "burst", "line"), (460800, 4.5e6, "burst",
                                  "line"), (921600, 4.5e6, "burst", "line"),
                                  (921600, 562500, "pair", "spi"), (921600, 562500, "burst",
                                  "spi"), (921600, 1.125e6, "pair", "spi")]:
        t = timing.frame_period_s(truth, baud, spi, mode, "tc")  # type: ignore[arg-type]
        pts.append(PeriodPoint(role, "tc", mode, baud, spi, t * (1 + 1e-7), t * 1e-7))
    fit = fit_timing(pts, McuProfile(byte_bits=10.0))
    new = fit.mcu(McuProfile(byte_bits=10.0))
    assert new.byte_bits == 10.0 and math.isclose(new.tc_idle_bits, 0.5, rel_tol=1e-5)
    assert fit.overlap and fit.overlap_resolved
    assert fit.gap_s == pytest.approx(2e-6, rel=1e-4)
    # fast-SPI points alone: no fixed time per frame proves the overlap (a gap >= 0 would
    # show without it); with every SPI read and every sensor check hidden (no check in this
    # truth) the gap is not resolved ...
    quiet = truth.model_copy(update={"sensor_check_interval_s": 0.0})
    fast = [dataclasses.replace(p, period_s=timing.frame_period_s(
        quiet, p.baud, p.spi_hz, p.read_mode, "tc") * (1 + 1e-7)) for p in pts[:3]]  # type: ignore[arg-type]
    hidden = fit_timing(fast, McuProfile(spi_overlaps_tx=False, sensor_check_interval_s=0.0))
    assert hidden.overlap and hidden.overlap_resolved and hidden.gap_s is None
    # ... while the sensor check, exposed at 921600 baud (SPI read + check 24.5 µs > one
    # byte 12.0 µs), shows it through its share of the period
    seen = fit_timing(pts[:3], McuProfile(spi_overlaps_tx=False))
    assert seen.overlap and seen.gap_s == pytest.approx(2e-6, rel=1e-2)
    # periods known to 5 %: neither hypothesis wins, the old flag is kept and flagged
    vague = [dataclasses.replace(p, stderr_s=0.05 * p.period_s) for p in pts]
    undecided = fit_timing(vague, McuProfile(spi_overlaps_tx=False))
    assert not undecided.overlap_resolved and undecided.overlap is False
    cal = summarise(Profile(), vague, None)
    assert "mcu.spi_overlaps_tx" not in cal.updates
    assert any(f.startswith("mcu.spi_overlaps_tx:") for f in cal.flags)


@pytest.mark.parametrize(
    "profile_text",
    ["", "profile: {mcu: {tc_idle_bits: 2.0}, coupling: {pulses: []}}\n",
     "profile:\n    mcu:\n        tc_idle_bits: 2.0   # four-space indent\n"
     "    coupling:\n        pulses: []        # kept verbatim\n# next\n"],
)
def test_write_replaces_only_the_profile(tmp_path: Path, profile_text: str) -> None:
    from benchctl.acquire.calibrate import write_bench_config

    head = "# my bench\nname: mine   # keep\nport:\n  url: \"sim://{config_dir}/x\"\n"
    tail = "simulator:\n  seed: 3   # keep me\n"
    src = tmp_path / "in.yaml"
    src.write_text(head + profile_text + tail)
    bench = load_bench(src)
    new = bench.profile.model_copy(update={"mcu": bench.profile.mcu.model_copy(
        update={"tc_idle_bits": 0.123456789, "spi_cs_gap_s": 2.5e-6})})
    dest = tmp_path / "sub" / "out.yaml"
    loaded = write_bench_config(bench, dest, new, {"mcu.tc_idle_bits": "measured ± 1"},
                                ["header line"])
    text = dest.read_text()
    assert loaded.profile.mcu.tc_idle_bits == pytest.approx(0.123456789, rel=1e-9)
    assert loaded.profile.mcu.spi_cs_gap_s == 2.5e-6
    assert text.startswith("# my bench\nname: mine   # keep\n")
    assert 'url: "sim://{config_dir}/../x"' in text and "seed: 3   # keep me" in text
    assert "# measured ± 1" in text and "# header line" in text
    if "kept verbatim" in profile_text:
        assert "        pulses: []        # kept verbatim" in text and "# next" in text
