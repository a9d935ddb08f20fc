"""The study's campaign figures (issue 21, item 4): the waterfall of every run's ASD against
the swept setting with the predicted comb teeth, comb spacing vs baud with its measured /
predicted residual panel, the ADEV overlay keyed to the swept value with a colour bar."""

from __future__ import annotations

import html
import json
import re

import numpy as np
import pytest
from test_report_render import synthetic_report, synthetic_run

from benchctl.report.compute.figures import campaign_figures
from benchctl.report.compute.figures import waterfall as wf
from benchctl.report.compute.figures.comb_sweep import comb_sweep
from benchctl.report.model import CampaignReport, Series, Uncertainty
from benchctl.report.reduce import mean_power_on_edges
from benchctl.report.render.plots import campaign as plots_campaign
from benchctl.report.render.plots import sweep
from benchctl.report.render.plots.waterfall import waterfall_svg

UNIT = re.compile(r"\[[^\]]+\]")


def _meta(svg: str, attr: str = "axes") -> list:
    m = re.search(rf'data-{attr}="([^"]*)"', svg)
    assert m, f"figure without data-{attr}"
    return json.loads(html.unescape(m.group(1)))


def test_mean_power_on_edges_keeps_the_level_and_a_lines_power() -> None:
    f = np.arange(0.0, 100.0, 0.1)
    a = np.full(f.size, 3.0)
    a[500] = 30.0  # one line, 100x the power of one bin
    edges = np.linspace(0.0, 100.0, 101)  # 10 points a bin
    out = mean_power_on_edges(f, a, edges)
    assert out.size == 100
    assert np.allclose(np.delete(out, 50), 3.0)  # a flat floor stays at its level
    assert out[50] == pytest.approx(np.sqrt((9 * 9.0 + 900.0) / 10))  # mean power, not max
    assert np.isnan(mean_power_on_edges(f[:5], a[:5], np.array([50.0, 60.0, 70.0]))).all()


def test_waterfall_rows_sorted_by_the_swept_value_with_teeth() -> None:
    runs = [synthetic_run(i, b) for i, b in enumerate((104000, 102000, 103000, 105000))]
    runs[2].metrics["expected_peak_spacing"] = 30.0
    data = wf.waterfall(runs)
    assert data is not None and data.param == "usart_baud"
    assert [r.value for r in data.rows] == [102000, 103000, 104000, 105000]
    assert data.f_edges_hz.size == wf.BINS + 1
    row = data.rows[1]  # run 2: its expected read-synchronous spacing, not the beat
    assert row.run_index == 2 and row.spacing_metric == "expected_peak_spacing"
    assert row.teeth_hz[:3] == pytest.approx([30.0, 60.0, 90.0])
    assert row.teeth_hz.max() <= data.f_edges_hz[-1]
    other = data.rows[0]  # no expected spacing: the predicted beat
    assert other.spacing_metric == "predicted_beat"
    assert other.spacing_hz == pytest.approx(runs[1].metrics["predicted_beat"])
    # the floor keeps its level (290 µg/√Hz in synthetic_run) after the reduction
    assert np.nanmedian(row.asd_ug_rthz) == pytest.approx(290.0, rel=0.1)


def test_waterfall_needs_three_runs_and_skips_unresolved_teeth() -> None:
    runs = [synthetic_run(i, 102000 + 1000 * i) for i in range(3)]
    assert wf.waterfall(runs[:2]) is None
    no_asd = synthetic_run(9, 106000)
    no_asd.psd = None
    assert wf.waterfall([*runs[:2], no_asd]) is None
    runs[1].metrics["expected_peak_spacing"] = 0.5  # below 3 bins of ~1.3 Hz
    data = wf.waterfall(runs)
    assert data is not None
    assert data.rows[1].teeth_hz.size == 0 and data.rows[1].spacing_hz == 0.5
    assert any("runs 1: predicted teeth not drawn" in n for n in data.notes)


def test_waterfall_figure_axes_units_colour_bar_and_legend() -> None:
    data = wf.waterfall([synthetic_run(i, 102000 + 1000 * i) for i in range(4)])
    svg = waterfall_svg(data)
    assert svg is not None and "<image" in svg  # the ASD as one raster, not 4800 paths
    (ax,) = _meta(svg)
    assert ax["x"] == "frequency [Hz] (linear)"
    assert ax["y"].startswith("usart_baud [bit/s]")
    assert ax["legend"] == ["predicted comb teeth: k × predicted beat (predicted_beat)"]
    assert _meta(svg, "colorbars") == ["ASD [dB re 1 µg/√Hz]"]
    assert waterfall_svg(None) is None


def test_comb_ratio_shows_a_comb_at_twice_the_prediction() -> None:
    runs = [synthetic_run(i, 102000 + 800 * i) for i in range(4)]
    for r in runs:
        r.metrics["expected_peak_spacing"] = r.metrics["predicted_beat"]
        r.metrics["peak_spacing"] = r.metrics["predicted_beat"]
        r.uncertainty["peak_spacing"] = Uncertainty("stderr", stderr=0.01)
    runs[2].metrics["peak_spacing"] = 2 * runs[2].metrics["predicted_beat"]
    del runs[3].metrics["peak_spacing"]  # no comb: the beat is shown, no ratio
    runs[3].metrics["beat"] = runs[3].metrics["predicted_beat"]
    data = comb_sweep(runs)
    assert data is not None and len(data.curves) == 1 and data.curves[0].group == "ODR 3200 Hz"
    by = {p.run_index: p for p in data.points}
    assert by[0].ratio == pytest.approx(1.0) and by[2].ratio == pytest.approx(2.0)
    assert by[2].ratio_err == pytest.approx(0.01 / runs[2].metrics["predicted_beat"])
    assert by[2].predicted_metric == "expected_peak_spacing"
    assert by[3].measured_metric == "beat" and by[3].ratio is None
    assert data.notes == ["runs 3: no comb in the PSD (the measured beat is shown), no ratio"]
    axes = _meta(sweep.peaks_vs_baud_svg(data))
    assert [a["y"] for a in axes] == ["comb spacing [Hz]", "measured / predicted [1]"]
    assert all(a["x"] == "achieved USART baud [bit/s]" for a in axes)
    assert "measured / predicted (±1σ), ODR 3200 Hz" in axes[1]["legend"]
    assert comb_sweep(runs[:1]) is None  # one baud: no sweep


def test_comb_groups_of_several_setups_have_distinct_labels() -> None:
    runs = [synthetic_run(i, 102000 + 1000 * (i % 2), odr=3200.0 if i < 2 else 1600.0)
            for i in range(4)]
    runs[3].settings["read_mode"] = "burst"
    data = comb_sweep(runs)
    labels = [c.group for c in data.curves]
    assert len(labels) == len(set(labels)) == 3
    assert "ODR 1600 Hz, read burst" in labels and "ODR 1600 Hz, read pair" in labels


def _adev_runs(n: int) -> list:
    out = []
    for i in range(n):
        r = synthetic_run(i, 102000 + 400 * i, odr=3200.0 if i % 2 else 1600.0)
        tau = r.adev.x
        from benchctl.report.compute.curves import Curve

        r.curves["adev"] = Curve({"tau_s": tau, "adev_g": r.adev.y * 1e-6,
                                  "ci_low_g": r.adev.lo * 1e-6, "ci_high_g": r.adev.hi * 1e-6},
                                 {"tau_s": "s", "adev_g": "g", "ci_low_g": "g", "ci_high_g": "g"})
        out.append(r)
    return out


def test_adev_overlay_colour_keyed_to_the_swept_value_no_repeats() -> None:
    runs = _adev_runs(12)
    colours, _ = plots_campaign.run_colours(runs, "usart_baud")
    assert len(set(colours)) == 12  # 12 bauds, 12 colours: none repeats (C0…C9 did)
    assert colours[0] != colours[10]
    svg = plots_campaign.overlay_adev_svg(runs, ["odr_hz", "usart_baud"])
    (ax,) = _meta(svg)
    assert UNIT.search(ax["x"]) and UNIT.search(ax["y"])
    assert _meta(svg, "colorbars") == ["usart_baud [bit/s]"]
    legend = ax["legend"]
    assert len(legend) == len(set(legend))  # two ODRs: each label once
    assert "its confidence interval (band)" in legend
    assert "odr_hz=1600.0" in legend and "odr_hz=3200.0" in legend
    assert svg.count('clip-path') > 12 and "fill-opacity" in svg  # CI bands drawn


def test_campaign_figures_on_the_page() -> None:
    from benchctl.report.render.html import page

    text = page.render(synthetic_report())
    assert 'data-plot="waterfall"' in text and 'class="waterfall-notes meta"' in text
    few = campaign_figures(CampaignReport("r", "c", synthetic_report().runs[:2], {}, {}, "t"))
    assert few.waterfall is None and 'data-plot="waterfall"' not in page.render(few)
    assert isinstance(few.runs[0].psd, Series)


def test_fit_legend_states_an_unsupported_terms_bound_once() -> None:
    """"B ≤=378 µg" (issue 21): an upper bound reads ``B ≤ 378 µg``, never with ``=``."""
    from benchctl.report.model import FitTerm
    from benchctl.report.render.plots.run import fit_label

    run = synthetic_run(0, 104000)
    run.fit_terms = [FitTerm("N", 290.0, "µg/√Hz", 285.0, 295.0),
                     FitTerm("B", None, "µg", upper_bound=378.0, supported=False)]
    text, adequate = fit_label(run, {"chi2_per_dof": 1.2, "model_adequate": True})
    assert text == "IEEE 952 fit: N=290 (285…295) µg/√Hz, B ≤ 378 µg; χ²/dof 1.2"
    assert adequate and "≤=" not in text


def test_a_categorical_sweep_gets_a_colour_bar_with_its_values() -> None:
    runs = _adev_runs(3)
    for r, mode in zip(runs, ("pair", "burst", "pair"), strict=True):
        r.settings = {"read_mode": mode}
    colours, mappable = plots_campaign.run_colours(runs, "read_mode")
    assert colours[0] == colours[2] != colours[1]  # keyed to the value
    assert mappable.levels == ["burst", "pair"]
    svg = plots_campaign.overlay_adev_svg(runs, ["read_mode"])
    assert _meta(svg, "colorbars") == ["read_mode [setting]"]
