"""Issue 19, finding 2 (report side): every headline number carries its uncertainty in
report.json, summary.csv, the terminal and ``analyze`` text, ``export`` and ``compare``.

The records come from generators written here (white noise + random walk, sample-and-hold of
updates), the run-level ones from the simulated bench (tests/sim_runs.py); the intervals are
the analysis library's, so the tests check that the report carries exactly those.
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import replace

import numpy as np
import pytest

from benchctl.analysis import RecordingAnalysis, analyze_samples
from benchctl.analysis.rate.repeats import change_indices, repeat_stats_from_histogram
from benchctl.report import model
from benchctl.report.compute.analyse import fill_report
from benchctl.report.compute.outcome import from_recording, from_run_analysis
from benchctl.report.model import CampaignReport, RunReport
from benchctl.report.render import terminal, writers
from benchctl.report.tools import compare
from benchctl.report.tools.analyze_run import print_run
from tests.sim_runs import paper_bench, sim_run

Fixture = tuple[RecordingAnalysis, RunReport]
TERMS = ("quantization_noise", "velocity_random_walk", "bias_instability",
         "acceleration_random_walk", "rate_ramp")


def white_plus_walk(seed: int, n: int = 1 << 17, fs: float = 100.0, white_g_rthz: float = 300e-6,
                    walk_g_rts: float = 2e-6) -> np.ndarray:
    """White noise (one-sided ASD ``white_g_rthz``) plus a random walk (K = ``walk_g_rts``), g."""
    rng = np.random.default_rng(seed)
    white = rng.standard_normal(n) * white_g_rthz * np.sqrt(fs / 2)
    walk = np.cumsum(rng.standard_normal(n)) * walk_g_rts / np.sqrt(fs)
    return white + walk


@pytest.fixture(scope="module")
def recorded() -> tuple[RecordingAnalysis, RunReport]:
    """A record's analysis and its report; the noise density's interval set as the analysis
    will (``noise_density_ci_ug_rthz``: declared, not yet computed by the analysis)."""
    rec = analyze_samples(white_plus_walk(1), 100.0)
    nd = rec.noise_density_ug_rthz
    rec = replace(rec, noise_density_ci_ug_rthz=(0.97 * nd, 1.04 * nd), noise_density_dof=2048.0)
    r = RunReport(path="rec.csv", run_id="rec", index=0, status="complete",
                  settings={"odr_hz": 100.0})
    fill_report(r, from_recording(rec))
    return rec, r


def test_report_json_metrics_carry_every_interval(recorded: Fixture) -> None:
    rec, run = recorded
    doc = writers.run_to_json(run)
    m = doc["metrics"]
    for name in TERMS:  # each term: a 1σ interval (supported) or an upper bound
        e = m[name]
        if e["supported"]:
            assert e["uncertainty"] == "interval" and e["confidence"] == 0.683
            assert e["low"] <= e["value"] <= e["high"]
        else:
            assert e["value"] is None and e["uncertainty"] == "upper_bound"
            assert e["upper_bound"] > 0
    n = rec.fit.terms["N"]
    assert m["velocity_random_walk"]["low"] == pytest.approx(n.low * 1e6, rel=1e-12)
    assert m["velocity_random_walk"]["high"] == pytest.approx(n.high * 1e6, rel=1e-12)
    mn = rec.allan.minimum  # the analysis' interval of the minimum itself
    assert m["adev_min"]["low"] == pytest.approx(mn.low_g * 1e6, rel=1e-12)
    assert m["adev_min"]["high"] == pytest.approx(mn.high_g * 1e6, rel=1e-12)
    assert m["adev_min"]["confidence"] == pytest.approx(mn.confidence)
    assert m["noise_density"]["low"] == pytest.approx(0.97 * rec.noise_density_ug_rthz)
    assert m["noise_density"]["dof"] == 2048.0
    assert m["tau_at_adev_min"]["uncertainty"] == "range"
    assert m["tau_at_adev_min"]["low"] <= m["tau_at_adev_min"]["value"]
    assert m["fit_chi2_per_dof"]["value"] == pytest.approx(rec.fit.chi2_per_dof)
    terms = {t["name"]: t for t in doc["fit_terms"]}
    assert set(terms) == {"Q", "N", "B", "K", "R"}  # plain names, bounds as upper_bound
    assert terms["N"]["low"] == m["velocity_random_walk"]["low"]


def test_summary_csv_terminal_and_analyze_text_show_them(recorded: Fixture) -> None:
    _, shown = recorded
    report = CampaignReport(results_dir="r", campaign_name="c", runs=[shown],
                            analysis_settings={}, versions={}, generated_utc="t")
    rows = list(csv.DictReader(io.StringIO(writers.summary_csv_text(report))))
    row = rows[0]
    for col in ("velocity_random_walk_low [µg/√Hz]", "velocity_random_walk_high [µg/√Hz]",
                "adev_min_low [µg]", "adev_min_high [µg]", "noise_density_low [µg/√Hz]"):
        assert float(row[col]) > 0, col
    assert float(row["velocity_random_walk_low [µg/√Hz]"]) == shown.uncertainty[
        "velocity_random_walk"].low  # full precision
    buf = io.StringIO()
    terminal.print_report(report, buf, tty=False)
    line = buf.getvalue().splitlines()[0]
    assert "velocity_random_walk [µg/√Hz]=" in line and "…" in line.split(
        "velocity_random_walk [µg/√Hz]=")[1].split()[0]
    assert "uncertainties: ± s: 1σ standard error" in buf.getvalue()
    buf = io.StringIO()
    print_run(shown, buf)
    text = buf.getvalue()
    for name in TERMS:
        line = next(ln for ln in text.splitlines() if ln.startswith(name + " "))
        assert "68.3 % interval" in line or line.startswith(f"{name} ≤"), line
    assert "adev_min = " in text and "(68.3 % interval" in text.split("adev_min = ")[1]


def test_run_metrics_carry_the_estimators_standard_errors() -> None:
    """Beat, comb spacing and the update rates (simulated bench, paper physics)."""
    ra, truth, _, _ = sim_run(paper_bench(), odr=3200, baud=103200, seconds=20)
    out = from_run_analysis(ra)
    assert out.uncertainty["beat"] == model.Uncertainty("stderr", stderr=ra.beat_stderr_hz)
    assert out.uncertainty["peak_spacing"].stderr == ra.recording.comb.spacing_stderr_hz
    assert out.uncertainty["update_rate_beat"].stderr == ra.update_rate_beat_stderr_hz
    assert out.metrics["update_rate"] is None  # < 2 frames per update: no phase-connected fit
    ra, truth, _, _ = sim_run(paper_bench(), odr=100, baud=19200, seconds=30)
    out = from_run_analysis(ra)
    u = out.uncertainty["update_rate"]
    assert u.kind == "stderr" and u.stderr == ra.update_rate.update_rate_stderr_hz
    assert abs(out.metrics["update_rate"] - truth.update_rate_hz) < 5 * u.stderr < 1e-5 * 97.2
    assert out.uncertainty["mean_repeats"].stderr == ra.repeats.mean_repeats_stderr


def test_the_paper_formula_bound_holds_for_every_period() -> None:
    """payload / (24 (repeats ± 1)) encloses the true update rate: 300 sample-and-hold records
    (own generator), frames per update P uniform in 2.05…60, 300 updates each: 300/300."""
    from benchctl.report.compute import uncertainty as unc

    rng = np.random.default_rng(19)
    frame_rate = 1000.0
    inside = 0
    periods = rng.uniform(2.05, 60.0, 300)
    for p in periods:
        n = int(300 * p)
        upd = np.floor((np.arange(n) + rng.uniform()) / p).astype(np.int64)
        values = rng.integers(-2000, 2000, upd[-1] + 1).astype(np.int16)
        _, _, (lengths, counts) = change_indices(values[upd - upd[0]], 1 << 20)
        st = repeat_stats_from_histogram(lengths, counts, n)
        b = unc.repeats_bound(24.0 * frame_rate, st.repeat_count)
        assert b is not None and b.low is not None and b.high is not None
        inside += b.low < frame_rate / p < b.high
    assert inside == periods.size


def _pair(a: float, b: float, sa: float | None, sb: float | None) -> tuple[RunReport, RunReport]:
    ra = RunReport(path="a", run_id="x", index=0, status="complete",
                   metrics={"noise_density": a})
    rb = RunReport(path="b", run_id="x", index=0, status="complete",
                   metrics={"noise_density": b})
    if sa is not None:
        ra.uncertainty["noise_density"] = model.Uncertainty("stderr", stderr=sa)
    if sb is not None:  # the same σ as a 68.3 % interval: sigma() is its half-width
        rb.uncertainty["noise_density"] = model.Uncertainty("interval", low=b - sb, high=b + sb,
                                                      confidence=0.683)
    return ra, rb


@pytest.mark.parametrize(("spec", "sa", "sb", "verdict"), [
    ("2sigma", 3.0, 4.0, "ok"),          # |diff| 9 = 1.8 σ (σ = 5)
    ("1.5σ", 3.0, 4.0, "BREACH"),
    ("2sigma", None, 4.0, "UNJUDGED"),   # no σ for A: a σ tolerance cannot judge
    ("1sigma", 3.0, 4.0, "BREACH"),
])
def test_compare_tolerance_in_standard_errors(spec: str, sa: float | None, sb: float | None,
                                             verdict: str) -> None:
    a, b = _pair(100.0, 109.0, sa, sb)
    tol = compare.parse_tolerances([f"noise_density={spec}"])
    row = compare.compare_runs([a], [b], tol).pairs[0].rows[0]
    assert row.verdict == verdict and row.breached == (verdict != "ok")
    if sa is not None:
        assert row.z == pytest.approx(9.0 / 5.0)


def test_compare_percent_and_sigma_the_larger_allowance_applies() -> None:
    a, b = _pair(100.0, 109.0, 3.0, 4.0)
    tol = compare.parse_tolerances(["noise_density=5", "noise_density=2sigma"])
    assert tol["noise_density"] == compare.Tolerance(pct=5.0, sigmas=2.0)
    cmp = compare.compare_runs([a], [b], tol)
    assert cmp.pairs[0].rows[0].verdict == "ok"  # 9 % > 5 %, but 1.8σ ≤ 2σ
    a, b = _pair(100.0, 109.0, None, None)  # no σ at all: the % tolerance still judges
    assert compare.compare_runs([a], [b], tol).pairs[0].rows[0].verdict == "BREACH"
    a, b = _pair(100.0, 109.0, 3.0, 4.0)
    text = "\n".join(compare.text_lines(compare.compare_runs([a], [b], tol)))
    assert "A 100.0 ± 3.0" in text and "(1.8σ)" in text and "ok (tolerance 5 % or 2σ)" in text
    doc = compare.comparison_json(cmp)
    assert json.dumps(doc) and doc["pairs"][0]["metrics"][0]["tolerance_sigma"] == 2.0


@pytest.mark.parametrize("bad", ["noise_density=-1sigma", "noise_density=twosigma",
                                 "update_rate_fit=1"])
def test_compare_bad_tolerances_are_one_line_errors(bad: str) -> None:
    from benchctl.errors import ConfigError

    with pytest.raises(ConfigError) as exc:
        compare.parse_tolerances([bad])
    assert "\n" not in str(exc.value)
    if bad.startswith("update_rate_fit"):
        assert "renamed: use update_rate" in str(exc.value)


def test_sigma_of_an_interval_at_another_level() -> None:
    u = model.Uncertainty("interval", low=80.0, high=120.0, confidence=0.95)
    assert u.sigma() == pytest.approx(20.0 / 1.959964, rel=1e-6)
    assert model.Uncertainty("bound", low=1.0, high=2.0).sigma() is None


def test_the_analysis_interval_of_the_adev_minimum_is_shown_when_it_has_one(
        recorded: Fixture) -> None:
    """``AllanResult.minimum`` (the interval of the minimum itself, at its own level) replaces
    the per-τ interval; ``AllanResult.warnings`` and the minimum's edge note become notes
    qualifying adev_min."""
    from benchctl.analysis.allan.limits import AdevMinimum

    rec, _ = recorded
    av = rec.allan
    assert av.minimum is not None  # the analysis computes it for a real record
    real = from_recording(rec).uncertainty["adev_min"]
    assert (real.low, real.high) == pytest.approx(
        (av.minimum.low_g * 1e6, av.minimum.high_g * 1e6), rel=1e-12)
    k = int(np.nanargmin(av.adev_g))
    lo, hi = 0.9 * av.adev_g[k], 1.2 * av.adev_g[k]
    warn = "intervals at τ ≥ 300 s rest on the mixture outside what it describes"
    edge = "the minimum is at the longest τ: the floor may lie beyond the grid"
    got = replace(av, minimum=AdevMinimum(float(av.adev_g[k]), float(av.tau_s[k]), lo, hi,
                                          0.95, True, edge), warnings=(warn,))
    out = from_recording(replace(rec, allan=got))
    u = out.uncertainty["adev_min"]
    assert (u.kind, u.confidence) == ("interval", 0.95)
    assert (u.low, u.high) == pytest.approx((lo * 1e6, hi * 1e6), rel=1e-12)
    assert u.sigma() == pytest.approx((hi - lo) * 1e6 / 2 / 1.959964, rel=1e-6)
    assert out.caveats["adev_min"] == [f"Allan deviation: {warn}", f"Allan deviation: {edge}"]
    assert f"Allan deviation: {warn}" in out.notes
    plain = from_recording(replace(rec, allan=replace(av, minimum=None, warnings=())))
    assert plain.uncertainty["adev_min"].low == pytest.approx(av.ci_low_g[k] * 1e6, rel=1e-12)
    assert "adev_min" not in plain.caveats


def test_the_record_notes_of_the_analysis_reach_every_output(recorded: Fixture) -> None:
    """``RecordingAnalysis.notes`` (e.g. the spectrum's "nperseg longer than the record"
    warning, filled by the analysis side) are run notes: report.json, analyze text."""
    rec, _ = recorded
    text = "nperseg 65536 is longer than the record (62491 samples): clipped to 62491"
    run = RunReport(path="rec.csv", run_id="rec", index=0, status="complete")
    fill_report(run, from_recording(replace(rec, notes=(text,))))
    assert text in run.notes and text in writers.run_to_json(run)["notes"]
    buf = io.StringIO()
    print_run(run, buf)
    assert f"note {run.notes.index(text) + 1}: {text}" in buf.getvalue().splitlines()


def test_an_interval_with_its_degrees_of_freedom_reads_as_one_phrase() -> None:
    from benchctl.report.tables import uncertainty_kind, uncertainty_text

    u = model.Uncertainty("interval", low=518.3, high=519.6, confidence=0.683, dof=344724.0)
    assert uncertainty_text(u) == "68.3 % interval 518.3…519.6, 344724 dof"
    assert uncertainty_kind(u) == "68.3 % interval (344724 dof)"
