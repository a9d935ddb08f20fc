"""Limit checks (pure): pass, fail above/below, axis filter, missing values, unknown names."""

from __future__ import annotations

import pytest
from test_report_render import synthetic_run

from benchctl.campaign.models import Limit
from benchctl.errors import ConfigError
from benchctl.report.compute import limits


def test_limits_pass_and_fail_with_lines() -> None:
    runs = [synthetic_run(0, 102000), synthetic_run(1, 103000, axis="z")]
    specs = limits.normalise([
        Limit(metric="noise_density", max=290.5),  # run0 290.0 passes, run1 291.0 fails
        Limit(metric="sync_losses", max=0),
        Limit(metric="torn_reads", max=2, axis="z"),  # only run1 (3 torn) is checked
        {"metric": "repeats", "min": 1.5},  # run0 1.0 fails
    ])
    failures = limits.check(runs, specs)
    got = {(f.run_id, f.metric) for f in failures}
    assert got == {("run1", "noise_density"), ("run1", "torn_reads"), ("run0", "repeats")}
    line = next(f for f in failures if f.metric == "noise_density").line()
    assert line == "run 1 run1: noise_density = 291 µg/√Hz, limit ≤ 290.5 µg/√Hz"
    line = next(f for f in failures if f.metric == "torn_reads").line()
    assert line == "run 1 run1: torn_reads (axis z) = 3, limit ≤ 2"


def test_missing_value_fails_and_bad_runs_are_skipped() -> None:
    good = synthetic_run(0, 102000)
    good.metrics["peak_spacing"] = None
    bad = synthetic_run(1, 115200, status="failed", error="x")
    failures = limits.check([good, bad], limits.normalise([{"metric": "peak_spacing", "min": 0}]))
    assert [(f.run_id, f.value) for f in failures] == [("run0", None)]
    assert "not computed" in failures[0].line()


def test_a_value_on_the_limit_passes() -> None:
    run = synthetic_run(0, 102000)  # sync_losses 0, torn_reads 3, repeats 1.0
    specs = limits.normalise([{"metric": "sync_losses", "max": 0},  # docs/report.md's example
                              {"metric": "torn_reads", "min": 3, "max": 3},
                              {"metric": "repeats", "min": 1.0}])
    assert limits.check([run], specs) == []
    assert [f.metric for f in limits.check([run], limits.normalise(
        [{"metric": "torn_reads", "max": 2.999}, {"metric": "repeats", "min": 1.001}]))] == [
        "torn_reads", "repeats"]


def test_min_max_band_description() -> None:
    spec = limits.LimitSpec("update_rate_error", min=-3, max=0)
    assert spec.describe() == "-3 … 0 %"


def test_unknown_metric_is_located() -> None:
    specs = limits.normalise([{"metric": "noise_density", "max": 1}, {"metric": "nois", "max": 1}])
    assert limits.unknown_metrics(specs) == [(1, "nois")]
    with pytest.raises(ConfigError) as exc:
        limits.check_known(specs, lambda loc: f"c.yaml:{loc[1] + 7}:13")
    msg = str(exc.value)
    assert msg.startswith("c.yaml:8:13: limits[1].metric: unknown metric 'nois' (allowed: frames,")
    limits.check_known(specs[:1], None)  # known names: no error


def test_every_unknown_metric_is_listed_one_line_each() -> None:
    specs = limits.normalise([{"metric": "nois", "max": 1}, {"metric": "frames", "min": 1},
                              {"metric": "bogus", "max": 2}])
    with pytest.raises(ConfigError) as exc:
        limits.check_known(specs, lambda loc: f"c.yaml:{loc[1] + 3}:13")
    lines = str(exc.value).splitlines()
    assert [ln.split(": unknown")[0] for ln in lines] == [
        "c.yaml:3:13: limits[0].metric", "c.yaml:5:13: limits[2].metric"]
