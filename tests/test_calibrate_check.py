"""``benchctl calibrate`` refuses to write a profile that fails its own check (issue 23 item 5):
exit 1 and nothing written, or with ``--force`` written with the failure recorded in it.

The measurement comes from a bench of our own (not benchctl's timing code): a firmware that,
under B2B pacing too, starts the SPI read only once the byte before the last has left the line,
so the read hides behind one byte, not two. Timing at a fast SPI clock cannot tell (the read is
hidden either way) and the fitted slow-SPI points are TC ones, so the held-out B2B checks with
slow SPI are where the fitted profile fails."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from cli_helpers import run_cli

import benchctl.commands.calibrate as calibrate_cmd
from benchctl.acquire.calibrate import CalibrationPlan, Measurement, StepResult
from benchctl.bench.protocol import EndLine, Identity
from benchctl.campaign.validation import load_bench

REPO = Path(__file__).resolve().parents[1]


def _period_s(baud_brr: int, spi_hz: float, read_mode: str, pacing: str) -> float:
    """This bench's frame period: 3 bytes of 10 (+1.1 idle under TC) bit times at 72 MHz/BRR,
    the SPI read (16 or 24 bits + 1 µs per transaction) hidden behind one byte only."""
    byte = (11.1 if pacing == "tc" else 10.0) * baud_brr / 72e6
    spi = (2 * (16 / spi_hz + 1e-6)) if read_mode == "pair" else 24 / spi_hz + 1e-6
    return 3 * byte + max(0.0, spi - byte)


def _measurement(bench_path: Path, plan: CalibrationPlan) -> Measurement:
    bench = load_bench(bench_path)
    rng = np.random.default_rng(7)
    results = []
    for step in plan.steps(bench.profile):
        brr = round(72e6 / step.baud)
        spi = 72e6 / next(d for d in (2, 4, 8, 16, 32, 64, 128, 256)
                          if 72e6 / d <= min(step.spi_hz, 5e6) * (1 + 1e-9))
        t = _period_s(brr, spi, step.read_mode, step.pacing)

        def end(n: int, period: float = t) -> EndLine:
            return EndLine(n, round(n * period * 1e6) + 40, 1000000, "DONE")

        res = StepResult(step, brr, 72e6 / brr, spi,
                         end(step.frames_short) if step.frames_short else None,
                         end(step.frames_long))
        if step.role == "clock":  # updates at 0.972 x 25 Hz read every t: values repeat
            k = np.arange(step.frames_long)
            update = np.floor(k * t * step.odr_hz * 0.972 + rng.uniform())
            values = rng.integers(240, 272, int(update.max()) + 1)
            res.samples = values[update.astype(int)].astype(np.int16)
        results.append(res)
    return Measurement(bench, Identity("benchctl-fw", "1.0.0", "test", "own-bench", 0xE6),
                       {"BAUD": "115200", "SPI": "2250000"}, None, results, 1.0)


@pytest.fixture
def own_bench(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    data = yaml.safe_load((REPO / "configs" / "sil.yaml").read_text())
    data["profile"]["mcu"]["sensor_check_interval_s"] = 0.0  # this firmware checks nothing
    data["port"]["url"] = str(tmp_path / "no-such-port")
    bench = tmp_path / "own.yaml"
    bench.write_text(yaml.safe_dump(data, sort_keys=False))

    def fake_measure(config: object, plan: CalibrationPlan, **_: object) -> Measurement:
        return _measurement(bench, plan)

    monkeypatch.setattr(calibrate_cmd, "measure", fake_measure)
    return bench


def test_own_bench_generator_is_not_the_model() -> None:
    """The generator differs from benchctl's model only where B2B meets a slow SPI clock."""
    from benchctl.bench import timing
    from benchctl.bench.config import McuProfile

    mcu = McuProfile(sensor_check_interval_s=0.0)
    fast = _period_s(78, 4.5e6, "burst", "b2b")
    assert fast == pytest.approx(timing.frame_period_s(mcu, 72e6 / 78, 4.5e6, "burst", "b2b"))
    slow = _period_s(78, 562500, "pair", "b2b")
    assert slow / timing.frame_period_s(mcu, 72e6 / 78, 562500, "pair", "b2b") - 1 > 0.1
    assert math.isclose(_period_s(78, 562500, "pair", "tc"),
                        timing.frame_period_s(mcu, 72e6 / 78, 562500, "pair", "tc"))


def test_failed_check_exits_1_and_writes_nothing(
    own_bench: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cal.yaml"
    code, stdout, err = run_cli(["calibrate", "--bench", str(own_bench), "--write", str(out),
                                 "--json"], capsys)
    assert code == 1, err
    assert not out.exists()
    doc = json.loads(stdout)
    assert doc["written"] is None
    fails = doc["check_failures"]
    assert fails and all("held-out b2b pair" in f for f in fails), fails
    assert "fails its own check" in err and "nothing written (--force" in err
    assert err.count("\n") <= 40 and "Traceback" not in err  # one message, no traceback


def test_force_writes_with_the_failure_recorded(
    own_bench: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cal.yaml"
    code, stdout, err = run_cli(["calibrate", "--bench", str(own_bench), "--write", str(out),
                                 "--force"], capsys)
    assert code == 1 and out.exists(), err
    text = out.read_text()
    assert "CHECK FAILED, written anyway with --force" in text
    assert "held-out b2b pair 923077 baud SPI 0.5625 MHz" in text
    assert "CHECK FAILED:" in stdout and "anyway (--force)" in err
    load_bench(out)  # still a valid bench config
