"""Renderers (HTML, JSON, CSV, terminal, plots) against synthetic run results."""

from __future__ import annotations

import csv
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest

from benchctl.bench import timing
from benchctl.bench.config import Profile
from benchctl.report.compute.figures import campaign_figures, comb_sweep
from benchctl.report.metrics import METRICS
from benchctl.report.model import CampaignReport, FitTerm, RunReport, Series
from benchctl.report.reduce import reduce_mean_power
from benchctl.report.render import terminal, writers
from benchctl.report.render.html import page as html
from benchctl.report.render.plots import run as plots
from benchctl.report.tables import fmt, summary_table


def synthetic_run(index: int, baud: int, *, odr: float = 3200.0, axis: str = "y",
                  status: str = "complete", error: str | None = None) -> RunReport:
    """A run result with every plot array filled (values are plausible, not computed)."""
    settings = {"odr_hz": odr, "usart_baud": baud, "spi_hz": 2.25e6, "axis": axis,
                "read_mode": "pair", "pacing": "tc", "repeat": 0}
    run = RunReport(path=f"/r/runs/{index:04d}_run{index}.h5", run_id=f"run{index}", index=index,
                    status=status, error=error, settings=settings)
    if status != "complete":
        return run
    pred = timing.predict(Profile(), odr, baud, 2.25e6, "pair")
    rng = np.random.default_rng(index)
    t = np.arange(500) / pred.frame_rate_hz
    f = np.linspace(0, pred.frame_rate_hz / 2, 20001)
    asd = 290 * (1 + 0.05 * rng.standard_normal(f.size)) ** 2
    peaks = [pred.beat_hz * k for k in range(1, 6)]
    for p in peaks:
        asd[np.argmin(abs(f - p))] *= 30
    tau = np.geomspace(1 / pred.frame_rate_hz, 100, 25)
    adev = 290 / np.sqrt(tau)
    run.excerpt = Series(t, 0.01 * rng.standard_normal(t.size))
    run.psd = Series(f, asd)
    run.peaks_hz = peaks
    run.adev = Series(tau, adev, adev * 0.9, adev * 1.1)
    run.adev_fits = {"IEEE 952 fit": adev * 1.01}
    run.fit_terms = [FitTerm("N", 290.0, "µg/√Hz"), FitTerm("B", 20.0, "µg")]
    run.raw_check = "raw bytes re-decoded: samples equal the stored samples"
    run.raw_matches = True
    run.metrics = {"frames": 100000, "sync_losses": 0, "torn_reads": 3, "repeats": 1.0 + index,
                   "update_rate": pred.update_rate_hz, "frame_rate": pred.frame_rate_hz,
                   "payload_rate": pred.payload_bits_per_s, "predicted_beat": pred.beat_hz,
                   "peak_spacing": pred.beat_hz * 1.001, "peak_count": len(peaks),
                   "noise_density": 290.0 + index, "adev_min": 100.0,
                   "velocity_random_walk": 289.0, "bias_instability": 20.0}
    return run


def synthetic_report(n: int = 3, with_failure: bool = True) -> CampaignReport:
    runs = [synthetic_run(i, 102000 + 1000 * i) for i in range(n)]
    if with_failure:
        runs.append(synthetic_run(n, 115200, status="failed",
                                  error="device did not answer <PING> after 3 tries"))
    return campaign_figures(CampaignReport(
        results_dir="/r", campaign_name="baud_sweep & <test>", runs=runs,
        analysis_settings={"psd_nperseg": 65536}, versions={"benchctl": "0.1.0"},
        generated_utc="2026-12-13T16:00:00Z"))


def test_html_is_self_contained_and_has_every_part(tmp_path: Path) -> None:
    report = synthetic_report()
    page = html.write_html(report, tmp_path / "report.html").read_text(encoding="utf-8")
    # no external resources of any kind
    assert "<script" not in page
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:|//)""", page)
    assert "@import" not in page
    assert re.findall(r"url\((?!#)", page) == []  # only references to ids inside the page
    # per run: three plots; campaign: rate vs ODR, beat curve, waterfall, noise vs the baud
    for r in report.good_runs:
        section = page.split(f'id="run-{r.run_id}"')[1].split("</section>")[0]
        for kind in ("excerpt", "psd", "adev"):
            assert f'data-plot="{kind}"' in section
    assert 'data-plot="beat"' in page and 'data-plot="rate"' in page
    assert 'data-plot="noise-usart_baud"' in page
    # failure listed with its (escaped) error text, campaign name escaped
    assert "device did not answer &lt;PING&gt; after 3 tries" in page
    assert "baud_sweep &amp; &lt;test&gt;" in page
    assert "noise_density [µg/√Hz]" in page
    assert 'data-plot="waterfall"' in page  # 3 runs with an ASD
    assert page.count("<svg") == 3 * 3 + 4  # runs x 3 + rate, beat, waterfall, noise
    ids = re.findall(r'\bid="([^"]+)"', page)
    assert len(ids) == len(set(ids)), "element ids must be unique across inline SVGs"


def test_json_has_units_ids_versions_settings(tmp_path: Path) -> None:
    report = synthetic_report()
    doc = json.loads(writers.write_json(report, tmp_path / "report.json").read_text("utf-8"))
    assert doc["versions"] == {"benchctl": "0.1.0"}
    assert doc["analysis_settings"] == {"psd_nperseg": 65536}
    assert [r["run_id"] for r in doc["runs"]] == ["run0", "run1", "run2", "run3"]
    m = doc["runs"][1]["metrics"]
    assert m["repeats"] == {"value": 2.0, "unit": ""}
    assert m["noise_density"]["unit"] == "µg/√Hz"
    assert doc["runs"][3]["status"] == "failed"
    assert doc["runs"][3]["error"].startswith("device did not answer")
    assert set(doc["metric_units"]) == set(METRICS)


def test_json_nan_becomes_null(tmp_path: Path) -> None:
    report = synthetic_report(1, with_failure=False)
    report.runs[0].metrics["peak_spacing"] = float("nan")
    doc = json.loads(writers.write_json(report, tmp_path / "r.json").read_text("utf-8"))
    assert doc["runs"][0]["metrics"]["peak_spacing"]["value"] is None


def test_csv_one_row_per_run_units_in_header() -> None:
    report = synthetic_report()
    rows = list(csv.reader(io.StringIO(writers.summary_csv_text(report))))
    header = rows[0]
    assert len(rows) == 1 + len(report.runs)
    assert "update_rate [Hz]" in header and "usart_baud [bit/s]" in header
    assert "noise_density [µg/√Hz]" in header
    col = header.index("update_rate [Hz]")
    assert float(rows[1][col]) == pytest.approx(report.runs[0].metrics["update_rate"], rel=1e-15)
    assert rows[4][header.index("status")] == "failed"
    assert rows[4][col] == ""


def test_terminal_line_mode_and_rich_mode() -> None:
    report = synthetic_report()
    buf = io.StringIO()
    terminal.print_report(report, buf, tty=False)
    lines = buf.getvalue().splitlines()
    assert len(lines) == len(report.runs) + 1  # one per run + the failure line
    assert lines[0].startswith("index=0 run_id=run0 status=complete")
    assert "update_rate [Hz]=" in lines[0]
    assert lines[-1].startswith("run 3 run3 failed: device did not answer")
    buf = io.StringIO()
    terminal.print_report(report, buf, tty=True)
    assert "┃" in buf.getvalue() or "│" in buf.getvalue()


def test_reduce_for_plot_preserves_level_of_a_flat_spectrum() -> None:
    """Mean-power reduction: a white ASD (chi-square scatter of a Welch PSD averaging 20
    segments, 40 degrees of freedom) keeps its median within 2 % on log and linear bins (a
    max-reduction drew it rising). The reduced level is the mean power (290), which the
    unreduced median underestimates by ≈ 0.7/ν (1.7 % here)."""
    rng = np.random.default_rng(7)
    f = np.linspace(0.0, 1600.0, 8193)
    asd = 290.0 * np.sqrt(rng.chisquare(40, f.size) / 40)
    for log in (True, False):
        rx, ry = plots.reduce_for_plot(f, asd, 300, log=log)
        assert rx.size <= 301
        assert np.median(ry) == pytest.approx(np.median(asd), rel=0.02)
        assert np.median(ry[-10:]) == pytest.approx(290.0, rel=0.03)
        lo, hi = ry[: ry.size // 4], ry[-ry.size // 4 :]  # no slope from bin population
        assert np.median(hi) / np.median(lo) == pytest.approx(1.0, rel=0.05)
    big = np.full(100_000, 2.0)
    _, ry = reduce_mean_power(np.arange(1.0, 100_001.0), big, 100, log=True)
    assert np.allclose(ry, 2.0)


def test_beat_curve_follows_timing_predict() -> None:
    prof = Profile()
    key = (3200.0, 2.25e6, "pair", "tc", "paper")
    c = comb_sweep._curve("g", prof, key, 100000, 108000)
    cx, cy = c.baud, c.beat_hz
    assert np.all(np.diff(cx) >= 0)
    i = len(cx) // 2
    brr = round(72e6 / cx[i])
    p = timing.predict(prof, 3200.0, 72e6 / brr, 2.25e6, "pair")
    assert cy[i] == pytest.approx(p.beat_hz, rel=1e-9)
    assert c.comb_spacing_hz is None  # skip regime: comb spacing = beat, not drawn twice
    # checked frames (5 bytes): the curve follows the format's own frame rate
    cyc = comb_sweep._curve("g", prof, (*key[:4], "checked"), 100000, 108000).beat_hz
    pc = timing.predict(prof, 3200.0, 72e6 / brr, 2.25e6, "pair", "tc", "checked")
    assert cyc[i] == pytest.approx(pc.beat_hz, rel=1e-9) and cyc[i] != pytest.approx(cy[i])
    # oversampled (ODR 400 @ 115200; this profile's clock is nominal): beat = f_u = 400 Hz,
    # the read-synchronous comb spacing |f_r - n f_u| = |3459.46 - 9 x 400| = 140.5 Hz
    o = comb_sweep._curve("g", prof, (400.0, 2.25e6, "burst", "tc", "paper"), 115190, 115210)
    po = timing.predict(prof, 400.0, 115200, 2.25e6, "burst")
    j = int(np.argmin(np.abs(o.baud - po.achieved_baud)))
    assert o.beat_hz[j] == pytest.approx(400.0, rel=1e-9)
    assert o.comb_spacing_hz is not None
    assert o.comb_spacing_hz[j] == pytest.approx(abs(po.frame_rate_hz - 9 * 400.0), rel=1e-9)


def test_summary_table_and_fmt() -> None:
    t = summary_table(synthetic_report())
    keys = [c.key for c in t.columns]
    assert keys[:3] == ["index", "run_id", "status"]
    assert "torn_reads" in keys
    assert fmt(None) == "" and fmt(3.0, integer=True) == "3" and fmt(24.3141) == "24.31"
    assert fmt(float("nan")) == "nan" and fmt(True) == "yes"


def test_selection_is_rendered_by_html_and_json_writers() -> None:
    """The report of some runs says which (html meta line, report.json ``selection``); the
    report of all runs has no selection line and ``selection: null``."""
    full = synthetic_report()
    assert "selection:" not in html.render(full)
    assert json.loads(writers.report_json_text(full))["selection"] is None
    part = synthetic_report()
    part.selection = {"text": "--only 1,2", "only": [1, 2], "k": [], "runs": 2, "of": 3}
    page = html.render(part)
    assert "<br>selection: --only 1,2: 2 of 3 runs<br>versions:" in page
    doc = json.loads(writers.report_json_text(part))
    assert doc["selection"]["runs"] == 2 and doc["selection"]["only"] == [1, 2]
