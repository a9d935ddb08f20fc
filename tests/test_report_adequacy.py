"""Issue 19, finding 1: "the model does not describe the data" is shown at the number.

χ²/dof and the adequacy verdict are metrics; the fit's warnings (and the bench model's) are the
run's notes and caveats of the numbers they qualify; report.html marks the run and draws the
fit dotted, its legend saying so; the terminal and ``benchctl analyze`` print the notes. The
record that the model cannot describe is white noise plus a sinusoid (generated here); the
real one is the ADIS16405 recording (χ²/dof ≈ 53 / 31.5 / 35 on x / y / z).
"""

from __future__ import annotations

import html
import io
import json
import os
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from benchctl.analysis import RecordingAnalysis, analyze_samples
from benchctl.report.compute.analyse import fill_report
from benchctl.report.compute.curves import recording_curves
from benchctl.report.compute.outcome import from_recording
from benchctl.report.model import CampaignReport, RunReport
from benchctl.report.render import terminal, writers
from benchctl.report.render.html import page
from benchctl.report.render.plots import run as plots
from benchctl.report.tools.analyze_run import print_run
from tests.cli_helpers import run_cli

REPO = Path(__file__).resolve().parents[1]
ADIS = (Path(os.environ["BENCHCTL_SHARED"]) if os.environ.get("BENCHCTL_SHARED")
        else REPO.parent / "shared") / "realdata" / "adis16405_smac" / "adis16405_imu1_accel_g.csv"
Fixture = tuple[RecordingAnalysis, RunReport]
TERMS = ("quantization_noise", "velocity_random_walk", "bias_instability",
         "acceleration_random_walk", "rate_ramp")
FS = 100.0


def record(line_g: float, seed: int = 0, n: int = 1 << 17) -> np.ndarray:
    """White noise (300 µg/√Hz one-sided) plus a 0.37 Hz sinusoid of amplitude ``line_g`` g."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS
    return (rng.standard_normal(n) * 300e-6 * np.sqrt(FS / 2)
            + line_g * np.sin(2 * np.pi * 0.37 * t))


def report_of(rec: RecordingAnalysis) -> RunReport:
    r = RunReport(path="rec.csv", run_id="rec", index=0, status="complete",
                  settings={"odr_hz": FS, "usart_baud": 19200, "axis": "x"})
    fill_report(r, from_recording(rec))
    r.curves = recording_curves(rec)
    return r


def legend_of(svg: str) -> list[str]:
    axes = json.loads(html.unescape(re.search(r'data-axes="([^"]*)"', svg).group(1)))
    return [t for ax in axes for t in ax["legend"]]


@pytest.fixture(scope="module")
def inadequate() -> tuple[RecordingAnalysis, RunReport]:
    rec = analyze_samples(record(3e-3), FS)
    assert rec.fit is not None and not rec.fit.model_adequate  # the generator's premise
    rec = replace(rec, bench_fit=replace(rec.bench_fit, warnings=("a1 is negative",)))
    return rec, report_of(rec)


def test_the_verdict_and_the_warnings_are_metrics_notes_and_caveats(inadequate: Fixture) -> None:
    rec, run = inadequate
    assert run.metrics["fit_model_adequate"] == 0
    assert run.metrics["fit_chi2_per_dof"] == pytest.approx(rec.fit.chi2_per_dof)
    fit_notes = [f"noise fit: {w}" for w in rec.fit.warnings]
    assert fit_notes and all(n in run.notes for n in fit_notes)
    assert "bench model: a1 is negative" in run.notes
    for name in (*TERMS, "fit_chi2_per_dof", "white_noise_density"):
        assert run.caveats[name] == fit_notes, name
    assert run.caveats["bench_a1"] == ["bench model: a1 is negative"]
    doc = writers.run_to_json(run)
    assert doc["metrics"]["fit_model_adequate"]["value"] == 0
    assert doc["metrics"]["velocity_random_walk"]["caveats"] == fit_notes
    assert any("model does not describe the data" in n for n in doc["notes"])


def test_the_page_marks_the_run_and_draws_the_fit_as_not_describing_it(
        inadequate: Fixture) -> None:
    _, run = inadequate
    text = page.run_section(run)
    assert 'data-adequate="no"' in text and "the model does not describe the data" in text
    assert '<tr class="caveat">' in text  # the qualified numbers' rows
    legend = legend_of(plots.adev_svg(run))
    fit = next(t for t in legend if t.startswith("IEEE 952 fit"))
    assert fit.endswith("— model does not describe the data") and "χ²/dof" in fit
    label, adequate = plots.fit_label(run, run.curves["fit_ieee952"].attrs)
    assert not adequate and label == fit


def test_an_adequate_fit_is_drawn_as_a_fit() -> None:
    rec = analyze_samples(record(0.0, seed=1), FS)
    assert rec.fit is not None and rec.fit.model_adequate
    run = report_of(rec)
    assert run.metrics["fit_model_adequate"] == 1
    assert not [n for n in run.notes if "does not describe" in n or n.startswith("noise fit")]
    assert 'data-adequate="no"' not in page.run_section(run)
    fit = next(t for t in legend_of(plots.adev_svg(run)) if t.startswith("IEEE 952 fit"))
    assert "does not describe" not in fit and "N=" in fit and "…" in fit  # N with its 1σ


def test_terminal_and_analyze_text_print_the_notes(inadequate: Fixture) -> None:
    _, run = inadequate
    report = CampaignReport(results_dir="r", campaign_name="c", runs=[run],
                            analysis_settings={}, versions={}, generated_utc="t")
    for tty in (False, True):
        buf = io.StringIO()
        terminal.print_report(report, buf, tty=tty)
        assert re.search(r"run 0 rec note \d+: noise fit: power-law model does not describe "
                         r"the data", " ".join(buf.getvalue().split()))
    buf = io.StringIO()
    print_run(run, buf)
    lines = buf.getvalue().splitlines()
    found = re.search(r"^note (\d+): noise fit: power-law model does not describe the data",
                      "\n".join(lines), re.M)
    assert found
    fit = next(ln for ln in lines if ln.startswith("fit IEEE 952: χ²/dof = "))
    assert fit.endswith("does NOT describe the data (see the notes)")
    n_line = next(ln for ln in lines if ln.startswith("velocity_random_walk"))
    refs = re.search(r"\[notes? ([\d, ]+)\]", n_line)  # N points at the adequacy note
    assert refs and found.group(1) in refs.group(1).replace(" ", "").split(","), n_line



def test_the_kalibr_file_of_an_inadequate_fit_says_so(inadequate: Fixture,
                                                       tmp_path: Path) -> None:
    import yaml

    from benchctl.report.tools.export import export_runs

    _, run = inadequate
    run.metrics.setdefault("frame_rate", FS)
    text = export_runs([run], tmp_path, ["metrics"], kalibr=True)[-1].read_text("utf-8")
    chi = run.metrics["fit_chi2_per_dof"]
    assert f"# WARNING: the power-law model does not describe the data (chi2/dof {chi:.3g})" in text
    assert yaml.safe_load(text)["accelerometer_noise_density"] > 0  # still valid YAML
    good = report_of(analyze_samples(record(0.0, seed=1), FS))
    good.metrics.setdefault("frame_rate", FS)
    text = export_runs([good], tmp_path / "g", ["metrics"], kalibr=True)[-1].read_text("utf-8")
    assert "WARNING" not in text

@pytest.mark.slow
@pytest.mark.skipif(not ADIS.is_file(), reason=f"real recording not available: {ADIS}")
def test_analyze_adis16405_shows_adequacy_and_every_term_with_its_interval(
        capsys: pytest.CaptureFixture[str]) -> None:
    args = ["analyze", str(ADIS), "--rate", "100", "--column", "accel_y_g", "--unit", "g"]
    code, out, err = run_cli(args, capsys)
    assert code == 0, err
    lines = out.splitlines()
    fit = next(ln for ln in lines if ln.startswith("fit IEEE 952: χ²/dof = "))
    assert float(fit.split("= ")[1].split()[0]) > 3 and "does NOT describe" in fit
    for name in TERMS:
        line = next(ln for ln in lines if ln.startswith(name + " "))
        assert "68.3 % interval" in line or line.startswith(f"{name} ≤"), line
        assert "[note" in line, line
    assert any(re.match(r"note \d+: noise fit: power-law model does not describe the data", ln)
               for ln in lines)
    code, out, err = run_cli([*args, "--json"], capsys)
    assert code == 0, err
    m = json.loads(out)["metrics"]
    assert m["fit_model_adequate"]["value"] == 0 and m["fit_chi2_per_dof"]["value"] > 3
    for name in TERMS:
        assert m[name]["uncertainty"] in ("interval", "upper_bound"), name
        assert m[name]["caveats"], name
