"""``expect:`` (issue 10): the Expectation model, selector matching and the pure evaluation."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError
from test_report_render import synthetic_run

from benchctl.campaign.models import Expectation
from benchctl.errors import ConfigError
from benchctl.report.compute import expect, limits
from benchctl.report.model import CampaignReport
from benchctl.report.render import writers
from tests.cli_helpers import run_cli

REPO = Path(__file__).resolve().parents[1]
BASE = (REPO / "campaigns" / "smoke.yaml").read_text(encoding="utf-8")


def test_model_accepts_values_lists_and_canonical_odr() -> None:
    e = Expectation(metric="repeats", value=72, tolerance_pct=2, odr_hz=25,  # type: ignore[arg-type]
                    usart_baud=[19200, 57600])  # type: ignore[arg-type]
    assert e.selectors() == {"odr_hz": [25.0], "usart_baud": [19200, 57600]}
    assert Expectation(metric="m", value=1, tolerance=0).selectors() == {}
    assert Expectation.model_validate({"metric": "m", "value": 1, "tolerance": 0,
                                       "odr_hz": 3.125}).odr_hz == [3.13]


@pytest.mark.parametrize("doc, problem", [
    ({"metric": "repeats", "value": 72}, "needs tolerance"),
    ({"metric": "repeats", "value": 72, "tolerance": -1}, "greater than or equal to 0"),
    ({"metric": "repeats", "value": "72", "tolerance": 1}, "valid number"),
    ({"metric": "repeats", "value": 72, "tolerance": 1, "odr_hz": 7}, "output data rate"),
    ({"metric": "repeats", "value": 72, "tolerance": 1, "colour": "red"}, "Extra inputs"),
    ({"metric": "repeats", "value": 72, "tolerance": 1, "axis": "w"}, "'x', 'y' or 'z'"),
    ({"value": 72, "tolerance": 1}, "Field required"),
])
def test_model_rejects(doc: dict[str, object], problem: str) -> None:
    with pytest.raises(ValidationError) as exc:
        Expectation.model_validate(doc)
    assert problem in str(exc.value)


@pytest.mark.parametrize("section, line, message", [
    ("expect: [{metric: bogus, value: 1, tolerance: 1}]\n", 13,
     "expect[0].metric: unknown metric 'bogus' (allowed: frames,"),
    ("expect:\n  - {metric: frames, value: 1, tolerance: 1}\n  - {metric: repets, value: 1, "
     "tolerance_pct: 2}\n", 15, "expect[1].metric: unknown metric 'repets' (allowed: frames,"),
    ("expect: [{metric: frames, value: 1}]\n", 13, "needs tolerance"),
    ("expect: [{metric: frames, value: 1, tolerance: 1, usart_baud: 57601}]\n", 13,
     "expect[0].usart_baud: no run of the campaign has usart_baud=57601"),
    ("expect: [{metric: frames, value: 1, tolerance: 1, baud: 57600}]\n", 13,
     "expect[0].baud: unknown key (allowed: metric, value, tolerance, tolerance_pct, odr_hz,"),
])
def test_validate_locates_bad_expectations(tmp_path: Path, capsys, section: str, line: int,
                                           message: str) -> None:
    camp = tmp_path / "c.yaml"
    camp.write_text(BASE + section, encoding="utf-8")
    code, out, err = run_cli(["validate", str(camp)], capsys)
    assert code == 2 and out == ""
    assert err.startswith(f"{camp}:{line}:"), err
    assert message in err, err


def test_validate_accepts_the_published_table() -> None:
    import subprocess
    import sys
    res = subprocess.run([sys.executable, "-m", "benchctl", "validate",
                          "campaigns/odr_sweep.yaml"], cwd=REPO, capture_output=True,
                         text=True, check=False, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout == "ok: campaigns/odr_sweep.yaml (3 runs)\n"


def _specs(*docs: dict[str, object]) -> list[expect.ExpectSpec]:
    return expect.normalise([Expectation.model_validate(d) for d in docs])


def test_evaluate_selects_runs_by_settings_and_flags_a_breach() -> None:
    runs = [synthetic_run(0, 102000), synthetic_run(1, 103000, axis="z"),
            synthetic_run(2, 103000, odr=1600)]
    # repeats = 1 + index; torn_reads = 3
    specs = _specs(
        {"metric": "repeats", "value": 2, "tolerance": 0.01, "usart_baud": 103000,
         "odr_hz": 3200},                                      # run 1 only: 2 -> ok
        {"metric": "repeats", "value": 3.2, "tolerance_pct": 5, "odr_hz": [1600]},  # run 2: 3
        {"metric": "torn_reads", "value": 3, "tolerance": 0},   # every run: ok (on the edge)
        {"metric": "frames", "value": 1, "tolerance": 0, "axis": "x"},  # no run
    )
    res = expect.evaluate(runs, specs)
    got = [(r.position, r.index, r.ok) for r in res]
    assert got == [(0, 1, True), (1, 2, False), (2, 0, True), (2, 1, True), (2, 2, True)]
    breach = res[1]
    assert breach.measured == 3.0 and breach.expected == 3.2
    assert breach.difference == pytest.approx(-0.2)
    assert breach.difference_pct == pytest.approx(-6.25)
    assert breach.tolerance == pytest.approx(0.16) and breach.tolerance_pct == 5
    assert expect.failure_line(breach) == (
        "run 2 run2: repeats = 3 (difference -0.2, -6.25 %), expected 3.2 ± 0.16")
    assert expect.unmatched(runs, specs) == [3]
    report = CampaignReport("r", "c", runs, {}, {}, "t", expectations=res)
    assert expect.check_lines(report, specs) == [
        "EXPECT FAIL run 2 run2: repeats = 3 (difference -0.2, -6.25 %), expected 3.2 ± 0.16",
        "EXPECT FAIL expect.3 frames = 1: no analysed run has axis=x",
    ]


def test_larger_tolerance_applies_missing_value_fails_bad_runs_skipped() -> None:
    good = synthetic_run(0, 102000)
    good.metrics["update_rate"] = None
    bad = synthetic_run(1, 102000, status="failed", error="x")
    specs = _specs({"metric": "payload_rate", "value": 8e4, "tolerance": 1e4,
                    "tolerance_pct": 1},          # allowance 1e4 (the larger)
                   {"metric": "update_rate", "value": 3000, "tolerance_pct": 50})
    res = expect.evaluate([good, bad], specs)
    assert [(r.index, r.metric, r.ok) for r in res] == [(0, "payload_rate", True),
                                                        (0, "update_rate", False)]
    assert res[0].tolerance == 1e4  # 1 % of 8e4 = 800 would fail 73.5 kbit/s
    assert res[1].measured is None and res[1].difference is None
    assert expect.failure_line(res[1]) == (
        "run 0 run0: update_rate = not computed, expected 3000 ± 1500 Hz")
    row = writers.expectation_json(res[1])
    assert set(row) >= {"index", "run_id", "metric", "unit", "expected", "measured",
                        "difference", "difference_pct", "tolerance", "ok"}
    assert row["unit"] == "Hz" and row["ok"] is False


def test_unknown_expect_metric_is_located() -> None:
    specs = expect.normalise([{"metric": "repeats", "value": 1, "tolerance": 0},
                              {"metric": "repeets", "value": 1, "tolerance": 0}])
    with pytest.raises(ConfigError) as exc:
        limits.check_known(specs, lambda loc: f"c.yaml:{loc[1] + 3}:5", section="expect")
    assert str(exc.value).startswith(
        "c.yaml:4:5: expect[1].metric: unknown metric 'repeets' (allowed: frames,")
