"""Filters in the report: ADEV/ASD overlays, the delay/bandwidth figure, the campaign table,
and ``--filter`` on ``benchctl report`` / ``benchctl analyze`` (through the real CLI)."""

from __future__ import annotations

import contextlib
import io
import json
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_report_cli import run_cli
from test_report_fixtures import campaign_text, make_results_dir, make_run_file

from benchctl import cli
from benchctl.analysis import AnalysisSettings, analyze_samples
from benchctl.report.compute.curves import recording_curves
from benchctl.report.compute.filters_campaign import campaign_filter_table
from benchctl.report.compute.outcome import filter_rows
from benchctl.report.model import RunReport
from benchctl.report.reduce import reduce_mean_power
from benchctl.report.render.html.filters import campaign_filters_html, filters_html
from benchctl.report.render.plots import filters as plots_filters
from benchctl.report.render.plots.run import MAX_PLOT_POINTS
from benchctl.report.tools import export

KALMAN = "kalman:q_g2=1e-08,r_g2=1e-06"  # T = 10 frames: settles within the 52 s runs
CAMPAIGN_FILTERS = "  filters:\n    - {name: kalman, q_g2: 1.0e-8, r_g2: 1.0e-6}\n"
RUN = {"n_frames": 30_000, "odr_hz": 100.0, "baud": 19200}  # 52 s at 576 frames/s


# --------------------------------------------------------------------------- figures (data)


@pytest.fixture(scope="module")
def run() -> RunReport:
    """A run report whose curves come from a real analysis with two filters."""
    rng = np.random.default_rng(5)
    fs = 100.0
    x = rng.normal(0, 300e-6 * np.sqrt(fs / 2), 60_000)
    s = AnalysisSettings(fit_min_tau_s=0.1,  # fits over part of the τ axis only
                         filters=({"name": "kalman", "q_g2": 1e-8, "r_g2": 1e-6},
                                  {"name": "lms", "order": 4}))
    rec = analyze_samples(x, fs, settings=s)
    return RunReport(path="t.h5", run_id="t", index=0, status="complete",
                     curves=recording_curves(rec), filters=filter_rows(rec))


@pytest.fixture
def drawn(monkeypatch: pytest.MonkeyPatch) -> list[list[dict[str, Any]]]:
    """Every figure the filter plots draw: per figure, per axes, its lines (label, x, y)."""
    figs: list[list[dict[str, Any]]] = []

    def capture(fig, prefix, adjust=None):
        figs.append([{"title": ax.get_title(), "lines": [
            (ln.get_label(), np.asarray(ln.get_xdata(), float), np.asarray(ln.get_ydata(), float),
             ln.get_linestyle()) for ln in ax.get_lines()]} for ax in fig.get_axes()])
        return "<svg></svg>"

    monkeypatch.setattr(plots_filters, "to_svg", capture)
    return figs


def test_adev_overlay_raw_and_each_filter_fits_over_their_range(run, drawn) -> None:
    assert plots_filters.filter_adev_svg(run) == "<svg></svg>"
    lines = drawn[0][0]["lines"]
    labels = [ln[0] for ln in lines if not ln[0].startswith("_")]
    assert labels[:3] == ["raw (unfiltered)", run.filters[1]["label"], run.filters[2]["label"]]
    assert run.filters[1]["label"] == "kalman:q_g2=1e-08,r_g2=1e-06"
    raw = run.curves["adev"]
    np.testing.assert_allclose(lines[0][1], raw.columns["tau_s"])
    np.testing.assert_allclose(lines[0][2], raw.columns["adev_g"] * 1e6)
    fits = [ln for ln in lines if ln[3] == "--" and ln[1].size]
    assert len(fits) >= 2  # the raw fit and at least one filter's
    ranges = [run.curves[n].attrs for n in run.curves if n.startswith("fit_ieee952")]
    for _, tau, _, _ in fits:  # each fit only inside one of the fitted τ ranges
        assert any(tau.min() >= a["tau_min_s"] * (1 - 1e-9)
                   and tau.max() <= a["tau_max_s"] * (1 + 1e-9) for a in ranges)
    assert all(tau.min() >= 0.1 for _, tau, _, _ in fits)  # not below the fitted range
    # a filter's fit starts where it has settled (T = 0.1 s: from 5 s on), not before
    settled = run.filters[1]["settled_tau_s"]
    assert settled is not None and settled >= 10 * 0.1
    assert run.curves["fit_ieee952_filter0"].columns["tau_s"].min() >= settled * (1 - 1e-9)
    assert "fit_ieee952_filter1" not in run.curves  # lms: still adapting, never settled


def test_asd_overlay_is_reduced_by_mean_power(run, drawn) -> None:
    plots_filters.filter_asd_svg(run)
    lines = drawn[0][0]["lines"]
    assert [ln[0] for ln in lines] == ["raw (unfiltered)", *[r["label"] for r in run.filters[1:]]]
    for (_, fx, ay, _), name in zip(lines, ["psd", "psd_filter0", "psd_filter1"], strict=True):
        c = run.curves[name]
        f, a = c.columns["f_hz"], c.columns["asd_ug_rthz"]
        keep = (f > 0) & (a > 0)
        ef, ea = reduce_mean_power(f[keep], a[keep], MAX_PLOT_POINTS, log=True)
        np.testing.assert_allclose(fx, ef)
        np.testing.assert_allclose(ay, ea)
        assert ay.size < a.size  # reduced ...
        big = np.max(a[keep][f[keep] > fx[-2]])
        assert ay[-1] < big  # ... by mean power, not by the bin maximum


def test_response_figure_shows_the_measured_data_unsmoothed(run, drawn) -> None:
    plots_filters.filter_response_svg(run, 0)
    step_ax, gain_ax, gd_ax = drawn[0]
    step, tr = run.curves["step_filter0"], run.curves["transfer_filter0"]
    np.testing.assert_array_equal(step_ax["lines"][0][1], step.columns["t_s"])
    np.testing.assert_array_equal(step_ax["lines"][0][2], step.columns["response"])
    g = tr.columns["gain"]
    np.testing.assert_array_equal(gain_ax["lines"][0][2], g[g > 0])
    gd_line = gd_ax["lines"][0]
    ref = float(np.mean(g[:3]))
    sel = g >= plots_filters.GROUP_DELAY_MIN_GAIN * ref
    np.testing.assert_array_equal(gd_line[2], tr.columns["group_delay_s"][sel])
    assert 0 < sel.sum() < g.size  # a low-pass: the stop band is left out, and said so
    assert "0.1" in gd_ax["title"]
    bw = tr.attrs["bandwidth_3db_hz"]  # the -3 dB marker is the measured bandwidth
    assert any(ln[0].startswith("−3 dB") and ln[1][0] == pytest.approx(bw)
               for ln in gain_ax["lines"])
    assert run.filters[1]["response"]["bandwidth_3db_hz"] == pytest.approx(bw)


def test_export_includes_the_filter_curves(run) -> None:
    assert export.curve_names(run, "adev")[-3:] == [  # the lms never settles: no fit
        "adev_filter0", "adev_filter1", "fit_ieee952_filter0"]
    assert export.curve_names(run, "psd")[-2:] == ["psd_filter0", "psd_filter1"]


# --------------------------------------------------------------------------- campaign table


def _row(label: str, status: str, ratio: tuple[float | None, float | None, float | None],
         before: bool, after: bool, nd: float, settled: float | None = 100.0) -> tuple:
    side = {"supported": before, "value": 1.0, "low": 0.9, "high": 1.1, "upper_bound": None}
    t = {"unit": "µg/√Hz", **side, "supported": after, "before": side, "status": status,
         "ratio": ratio[0], "ratio_low": ratio[1], "ratio_high": ratio[2], "caveat": None}
    common = {"causal": True, "delay_s": 0.0, "bandwidth_hz": None, "description": "",
              "model_adequate": True, "settled": ""}
    raw = {**common, "label": "raw", "terms": {"N": {**side, "unit": "µg/√Hz"}},
           "noise_density": 100.0, "noise_density_ratio": 1.0, "settled_tau_s": None,
           "response": None}
    return raw, {**common, "label": label, "terms": {"N": t}, "noise_density": 100.0 * nd,
                 "noise_density_ratio": nd, "settled_tau_s": settled,
                 "response": {"bandwidth_3db_hz": nd * 10, "noise_bandwidth_hz": None,
                              "delay_s": 1.0}}


def _campaign(cases: list[tuple]) -> list[RunReport]:
    runs = []
    for i, case in enumerate(cases):
        raw, row = _row("f", *case)
        runs.append(RunReport(path="", run_id=f"r{i}", index=i, status="complete",
                              filters=[raw, row]))
    return runs


def test_campaign_table_summarises_the_run_rows() -> None:
    runs = _campaign([("unchanged", (0.5, 0.3, 1.2), True, True, 0.1),
                      ("removed (bound)", (None, 0.0, 0.2), True, False, 0.3, None),
                      ("unchanged", (0.8, 0.6, 1.1), True, True, 0.2),
                      ("not resolved", (None, None, None), True, False, 0.4),
                      ("unchanged", (0.6, 0.4, None), True, True, 0.4)])
    runs.append(RunReport(path="", run_id="x", index=9, status="complete"))  # no filters
    (entry,) = campaign_filter_table(runs)
    assert entry["filter"] == "f" and entry["position"] == 0 and entry["runs"] == 5
    n = entry["terms"]["N"]
    assert n["ratio"] == {"median": 0.6, "min": 0.5, "max": 0.8, "n": 3}
    assert n["status"] == {"changed": 0, "unchanged": 3, "removed (bound)": 1,
                           "not resolved": 1}
    assert n["verdict"] == "mixed"
    # hull over the decided runs; one unchanged interval is unbounded above
    assert n["ratio_interval"] == {"low": 0.0, "high": None}
    assert n["supported_before"] == 5 and n["supported_after"] == 3
    assert entry["noise_density_ratio"]["median"] == pytest.approx(0.3)
    assert entry["settled_tau_s"] == {"median": 100.0, "min": 100.0, "max": 100.0, "n": 4}
    assert entry["response"]["bandwidth_3db_hz"]["max"] == pytest.approx(4.0)
    assert entry["response"]["noise_bandwidth_hz"] == {"median": None, "min": None,
                                                      "max": None, "n": 0}
    same = campaign_filter_table(_campaign([("unchanged", (1.0, 0.8, 1.3), True, True, 0.1),
                                            ("unchanged", (0.9, 0.7, 1.2), True, True, 0.1)]))
    t = same[0]["terms"]["N"]
    assert t["verdict"] == "unchanged"
    assert t["ratio_interval"] == {"low": 0.7, "high": 1.3}
    html = campaign_filters_html(same)
    assert "unchanged; ×0.95 [0.9, 1] (n=2); intervals within [0.7, 1.3]; unchanged 2 of 2" in html


def test_run_table_says_before_after_ratio_and_status() -> None:
    raw, row = _row("f", "unchanged", (1.02, 0.8, 1.3), True, True, 0.1)
    removed = {**row["terms"]["N"], "supported": False, "value": None, "upper_bound": 0.05,
               "status": "removed (bound)", "ratio": None, "ratio_low": 0.0,
               "ratio_high": 0.056, "tau_min_s": 0.01, "tau_max_s": 2.5}
    gone = {**row, "label": "g", "terms": {"N": removed}, "settled": "fitted over τ ≥ 100 s"}
    html = filters_html([raw, {**row, "settled": "fitted over τ ≥ 100 s"}, gone])
    assert "1 [0.9, 1.1] → 1 [0.9, 1.1]; ×1.02 [0.8, 1.3] unchanged" in html
    assert "1 [0.9, 1.1] → ≤ 0.05; ×≤ 0.056 removed (bound) at τ 0.01–2.5 s" in html
    assert html.count("<li>") == 2 and "fitted over τ ≥ 100 s" in html
    scaled = {**row["terms"]["N"], "basis": "raw fit × ADEV ratio", "tau_min_s": 164.0,
              "tau_max_s": 1311.0}
    html = filters_html([raw, {**row, "terms": {"N": scaled}}])
    assert "unchanged (after = raw × the filtered/raw ADEV ratio at τ 164–1.31e+03 s)" in html


# --------------------------------------------------------------------------- the real CLI


@pytest.fixture(scope="module")
def reported(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two runs whose campaign has a Kalman filter, reported with ``--filter lms:order=4``
    (the variant report's folder)."""
    d = make_results_dir(tmp_path_factory.mktemp("filters"), [RUN, {**RUN, "seed": 1}],
                         text=campaign_text("synthetic", analysis=CAMPAIGN_FILTERS))
    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stdout(io.StringIO()):
        mp.setattr(sys, "argv", ["benchctl", "report", str(d), "--jobs", "2",
                                 "--filter", "lms:order=4"])
        try:
            cli.main()
        except SystemExit as exc:
            assert not exc.code, exc
    [variant] = (d / "reports").iterdir()  # --filter: a variant report, beside the campaign's
    return variant


def test_report_filter_option_is_added_after_the_campaign_filters(reported: Path) -> None:
    doc = json.loads((reported / "report.json").read_text("utf-8"))
    assert [f["name"] for f in doc["analysis_settings"]["filters"]] == ["kalman", "lms"]
    for r in doc["runs"]:
        assert [row["label"] for row in r["filters"]] == ["raw", KALMAN, "lms:order=4"]
        assert r["filters"][2]["response"]["noise_bandwidth_hz"] > 0


def test_report_json_campaign_table_matches_the_run_rows(reported: Path) -> None:
    doc = json.loads((reported / "report.json").read_text("utf-8"))
    table = doc["filters_campaign"]
    assert [(e["position"], e["filter"], e["runs"]) for e in table] == [
        (0, KALMAN, 2), (1, "lms:order=4", 2)]
    counted = 0
    for e in table:
        rows = [r["filters"][e["position"] + 1] for r in doc["runs"]]
        raws = [r["filters"][0] for r in doc["runs"]]
        nd = [r["noise_density_ratio"] for r in rows]
        assert e["noise_density_ratio"]["median"] == pytest.approx(float(np.median(nd)))
        for name, t in e["terms"].items():
            ratios = [r["terms"][name]["ratio"] for r in rows
                      if r["terms"][name]["ratio"] is not None]
            assert t["ratio"]["n"] == len(ratios)
            if ratios:
                counted += 1
                assert t["ratio"]["median"] == pytest.approx(float(np.median(ratios)))
                assert t["ratio"]["min"] == pytest.approx(min(ratios))
                assert t["ratio"]["max"] == pytest.approx(max(ratios))
            assert t["supported_before"] == sum(r["terms"][name]["supported"] for r in raws)
            assert t["supported_after"] == sum(r["terms"][name]["supported"] for r in rows)
            statuses = [r["terms"][name]["status"] for r in rows]
            assert t["status"] == {s: statuses.count(s) for s in t["status"]}
            assert t["verdict"] == (statuses[0] if len(set(statuses)) == 1 else "mixed")
    assert counted >= 1  # at least one term supported before and after in both runs


def test_html_has_overlays_response_figures_and_the_campaign_table(reported: Path) -> None:
    page = (reported / "report.html").read_text("utf-8")
    runs = page.split('<section class="run"')[1:]
    assert len(runs) == 2
    for sec in runs:
        for kind in ("filter-adev", "filter-asd", "filter-response-0", "filter-response-1"):
            assert sec.count(f'data-plot="{kind}"') == 1, kind
        adev = re.search(r'data-plot="filter-adev">(.*?)</figure>', sec, re.S).group(1)
        assert "<svg" in adev and KALMAN in adev and "lms:order=4" in adev  # labelled
        assert 'class="filters"' in sec
    campaign = page.split("<h2>Runs</h2>")[0]
    table = re.search(r'<table class="filters-campaign">(.*?)</table>', campaign, re.S).group(1)
    assert table.count("<tr>") == 1 + 2 and KALMAN in table and "lms:order=4" in table
    doc = json.loads((reported / "report.json").read_text("utf-8"))
    nd = doc["filters_campaign"][1]["noise_density_ratio"]
    assert f"×{nd['median']:.3g} [{nd['min']:.3g}, {nd['max']:.3g}] (n=2)" in table


@pytest.fixture(scope="module")
def run_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_run_file(tmp_path_factory.mktemp("one") / "0000_r000.h5", **RUN,
                         text=campaign_text("synthetic", analysis=CAMPAIGN_FILTERS))


def test_analyze_filter_option_adds_a_filter_row(run_file: Path, monkeypatch, capsys) -> None:
    code, out, err = run_cli(["analyze", str(run_file), "--filter", "lms:order=4", "--json"],
                             monkeypatch, capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert [r["label"] for r in doc["filters"]] == ["raw", KALMAN, "lms:order=4"]
    lms = doc["filters"][2]
    assert lms["noise_density_ratio"] < 1.0  # a predictor: some noise removed
    assert {"adev_filter1", "step_filter1", "transfer_filter1"} <= set(doc["curves"])
    # fitted only where it has settled: the 4-tap LMS still adapts over 52 s
    assert ("fit_ieee952_filter1" in doc["curves"]) == (lms["settled_tau_s"] is not None)
    # --set filters=[] drops the campaign's filters first: --filter then replaces them
    code, out, err = run_cli(["analyze", str(run_file), "--set", "filters=[]", "--filter",
                              "lms:order=4"], monkeypatch, capsys)
    assert code == 0, err
    lines = [ln for ln in out.splitlines() if ln.startswith("filter ")]
    assert len(lines) == 1 and lines[0].startswith("filter lms:order=4: noise_density = ")
    assert "−3 dB" in lines[0]
    for name, t in lms["terms"].items():  # each term as in the table: before → after, status
        assert f"{name} [{t['unit']}] " in lines[0] and t["status"] in lines[0]
    assert "→" in lines[0]
    assert ("never settled" in lines[0]) == (lms["settled_tau_s"] is None)


def test_analyze_csv_takes_filter_too(tmp_path: Path, monkeypatch, capsys) -> None:
    rng = np.random.default_rng(2)
    x = rng.normal(0, 2e-3, 20_000)
    p = tmp_path / "r.csv"
    p.write_text("ax\n" + "\n".join(repr(float(v)) for v in x) + "\n", encoding="utf-8")
    code, out, err = run_cli(["analyze", str(p), "--rate", "100", "--column", "ax", "--unit",
                              "g", "--filter", "wavelet", "--json"], monkeypatch, capsys)
    assert code == 0, err
    assert [r["label"] for r in json.loads(out)["filters"]] == ["raw", "wavelet"]


@pytest.mark.parametrize("command", ["analyze", "report"])
@pytest.mark.parametrize(("value", "expected"), [
    ("foo", "--filter 'foo': unknown filter 'foo' (allowed: rls, lms, kalman, wavelet)"),
    ("lms:mu=5", "--filter 'lms:mu=5': mu: 5: input should be less than 2 (allowed: float"),
    ("rls:ordr=3", "--filter 'rls:ordr=3': unknown parameter 'ordr' (allowed: label, order"),
    ("kalman:q_g2=1", "--filter 'kalman:q_g2=1': give q_g2 and r_g2 (missing: r_g2)"),
    ("rls:order", "--filter 'rls:order': 'order' is not k=v"),
])
def test_bad_filter_is_one_line_exit_2(command: str, value: str, expected: str, run_file: Path,
                                       monkeypatch, capsys) -> None:
    target = run_file if command == "analyze" else run_file.parent
    code, out, err = run_cli([command, str(target), "--filter", value], monkeypatch, capsys)
    assert code == 2
    assert err.startswith(f"benchctl: {expected}"), err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in out + err
