"""Issue 19, finding 7: notes for signal.

* A note every analysed run has (the same sentence up to its numbers) is stated once in the
  campaign's notes, not in every run; notes that qualify a number stay with the run.
* The headline ``update_rate`` is the phase-connected fit with its standard error (the
  mean-repeats rate is biased by +0.22 % at ODR 100 / 19200 on the paper bench); the paper's
  payload / (24 x repeats) is its own metric, ``actual_update_rate``.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchctl.report.compute.outcome import from_run_analysis
from benchctl.report.model import RunReport
from tests.cli_helpers import run_cli
from tests.sim_runs import paper_bench, sim_run

REPO = Path(__file__).resolve().parents[1]


def _run(i: int, notes: list[str], caveats: dict[str, list[str]] | None = None,
         status: str = "complete") -> RunReport:
    return RunReport(path=f"{i}.h5", run_id=f"r{i}", index=i, status=status, notes=list(notes),
                     caveats=caveats or {})


def test_a_note_of_every_run_moves_to_the_campaign_once_with_its_ranges() -> None:
    from benchctl.report.compute.notes import hoist_common_notes

    fit = "noise fit: chi2/dof = 9.0 (threshold 3)"
    runs = [_run(0, ["host rate 1.2e+08 bit/s vs MCU 7.3e+04 bit/s by more than 5%", "a", fit],
                 {"velocity_random_walk": [fit]}),
            _run(1, ["host rate 1.5e+08 bit/s vs MCU 7.6e+04 bit/s by more than 5%", fit],
                 {"velocity_random_walk": [fit]}),
            _run(2, ["host rate 1.3e+08 bit/s vs MCU 7.4e+04 bit/s by more than 5%", fit],
                 {"velocity_random_walk": [fit]}),
            _run(3, ["never analysed"], status="failed")]
    out = hoist_common_notes(runs)
    assert out == ["every analysed run (3 of 3): host rate 1.2e+08…1.5e+08 bit/s vs MCU "
                   "7.3e+04…7.6e+04 bit/s by more than 5%"]
    assert runs[0].notes == ["a", fit]  # a note of one run stays; caveats always stay
    assert runs[1].notes == [fit] and runs[2].notes == [fit]
    assert runs[3].notes == ["never analysed"]
    single = [_run(0, ["host rate 1.2e+08 bit/s"])]
    assert hoist_common_notes(single) == [] and single[0].notes == ["host rate 1.2e+08 bit/s"]


def test_a_campaign_on_a_virtual_time_bench_states_the_host_clock_note_once(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """campaigns/smoke.yaml on the built-in simulated bench (host clock not following the
    stream): the report says so once, in the campaign's notes, and no run repeats it."""
    out = tmp_path / "results"
    code, _, err = run_cli(["run", str(REPO / "campaigns" / "smoke.yaml"), "--out", str(out)],
                           capsys)
    assert code == 0, err
    code, text, err = run_cli(["report", str(out), "--jobs", "1"], capsys)
    assert code == 0, err
    doc = json.loads((out / "smoke" / "latest" / "report.json").read_text("utf-8"))
    assert doc["schema"] == 2
    assert [r["error"] for r in doc["runs"]] == [None] * 3  # every run analysed
    for r in doc["runs"]:  # a held-sample run's minimum lies in its own interval
        a = r["metrics"]["adev_min"]
        if a["value"] is not None:
            assert a["low"] <= a["value"] <= a["high"], a
    host = [n for n in doc["notes"] if "host-clock payload rate" in n]
    assert len(host) == 1 and host[0].startswith("every analysed run (3 of 3): ")
    assert not any("host-clock" in n for r in doc["runs"] for n in r["notes"])
    assert text.count("host-clock payload rate") == 1 and "note: every analysed run" in text
    page = (out / "smoke" / "latest" / "report.html").read_text("utf-8")
    assert page.count("host-clock payload rate") == 1 and "Campaign notes" in page


def test_the_headline_update_rate_is_the_phase_connected_fit() -> None:
    """ODR 100 Hz at 19200 baud, y axis, pair reads, 120 s (campaigns/odr_sweep.yaml's third
    run): ``update_rate`` is the bench's true rate within 1e-6 and 5 standard errors;
    ``actual_update_rate`` is the paper's formula with the integer repeat count."""
    ra, truth, _, _ = sim_run(paper_bench(), odr=100, baud=19200, seconds=120)
    out = from_run_analysis(ra)
    m = out.metrics
    assert m["update_rate"] == pytest.approx(truth.update_rate_hz, rel=1e-6)
    assert abs(m["update_rate"] - truth.update_rate_hz) <= 5 * out.uncertainty[
        "update_rate"].stderr
    assert m["actual_update_rate"] == pytest.approx(
        m["payload_rate"] / (24 * m["repeats"]), rel=1e-12)
    assert m["update_rate_mean_repeats"] == pytest.approx(ra.effective_update_hz_mean)
    assert "update_rate_fit" not in m and "update_rate_mode" not in m
