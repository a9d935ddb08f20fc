"""Report figures: units on every axis, the linear comb panel, torn-event spectrum, overlays,
one unit per axis on the noise-vs-setting plot."""

from __future__ import annotations

import html
import json
import re

import numpy as np
import pytest

from benchctl.analysis import analyze_samples
from benchctl.report.compute import curves as cv
from benchctl.report.metrics import unit_of
from benchctl.report.model import RunReport, Series
from benchctl.report.render.plots import campaign as plots_campaign
from benchctl.report.render.plots import run as plots

UNIT = re.compile(r"\[[^\]]+\]")


def _axes(svg: str) -> list[dict[str, str]]:
    m = re.search(r'data-axes="([^"]*)"', svg)
    assert m, "figure without axis metadata"
    return json.loads(html.unescape(m.group(1)))


@pytest.fixture(scope="module")
def runs() -> list[RunReport]:
    out = []
    for i, baud in enumerate((102800, 104200)):
        rng = np.random.default_rng(i)
        fs, n = 3200.0, 64_000
        t = np.arange(n) / fs
        spacing = 20.0 + 10 * i
        comb = sum(3e-4 * np.sin(2 * np.pi * k * spacing * t) for k in range(1, 9))
        rec = analyze_samples(rng.normal(0, 0.012, n) + comb, fs)
        r = RunReport(path=f"{i}.h5", run_id=f"r{i}", index=i, status="complete",
                      settings={"usart_baud": baud, "read_mode": "pair"},
                      metrics={"noise_density": rec.noise_density_ug_rthz,
                               "peak_spacing": spacing, "bias_instability": 50.0 + i,
                               "adev_min": 40.0 + i, "torn_reads": 12,
                               "velocity_random_walk": 200.0 + i,
                               "white_noise_density": (200.0 + i) * 2**0.5})
        r.curves = cv.recording_curves(rec)
        r.curves["torn_psd"] = cv.Curve({"f_hz": rec.psd.freq_hz,
                                         "psd_per_hz": rec.psd.psd_g2_hz * 1e3},
                                        {"f_hz": "Hz", "psd_per_hz": "1/Hz"})
        r.adev = Series(rec.allan.tau_s, rec.allan.adev_g * 1e6, rec.allan.ci_low_g * 1e6,
                        rec.allan.ci_high_g * 1e6)
        r.excerpt = Series(t[:500], (rng.normal(0, 0.012, n) + comb)[:500])
        out.append(r)
    return out


def test_every_run_figure_has_labelled_axes_with_units(runs) -> None:
    svgs = plots.run_svgs(runs[0])
    assert set(svgs) == {"excerpt", "psd", "comb", "torn", "adev"}
    for kind, svg in svgs.items():
        for ax in _axes(svg):
            assert UNIT.search(ax["x"]) and UNIT.search(ax["y"]), (kind, ax)


def test_comb_panel_is_linear_over_ten_multiples(runs) -> None:
    ax = _axes(plots.comb_svg(runs[0]))[0]
    assert "linear" in ax["x"]
    assert pytest.approx(10.5) == plots.COMB_PANEL_MULTIPLES
    no_spacing = RunReport(path="x", run_id="x", index=0, status="complete",
                           curves=runs[0].curves)
    assert plots.comb_svg(no_spacing) is None  # nothing to scale the panel by


def test_campaign_overlays_and_noise_panels(runs) -> None:
    params = ["usart_baud"]
    for svg in (plots_campaign.overlay_adev_svg(runs, params),
                plots_campaign.overlay_asd_svg(runs, params)):
        assert svg is not None
        ax = _axes(svg)[0]
        assert UNIT.search(ax["x"]) and UNIT.search(ax["y"])
    assert plots_campaign.overlay_adev_svg(runs[:1], params) is None
    axes = _axes(plots_campaign.noise_vs_param_svg(runs, "usart_baud", unit_of))
    assert len(axes) == 2  # µg/√Hz and µg apart
    assert {ax["y"] for ax in axes} == {"noise term [µg/√Hz]", "noise term [µg]"}
    assert all(ax["x"] == "usart_baud [bit/s]" for ax in axes)
    [density] = [ax for ax in axes if ax["y"] == "noise term [µg/√Hz]"]
    # the band density beside the fit's one-sided white density (N·√2), never N (√2 apart)
    assert {"noise_density", "white_noise_density"} <= set(density["legend"])
    assert "velocity_random_walk" not in density["legend"]
    cat = _axes(plots_campaign.noise_vs_param_svg(runs, "read_mode", unit_of))
    assert all(ax["x"] == "read_mode [setting]" for ax in cat)


def test_the_excerpt_marks_its_torn_reads(runs) -> None:
    """Torn reads inside the excerpt are marked (and counted in the legend); none: no marks."""
    r = runs[0]
    assert "torn" not in " ".join(_axes(plots.excerpt_svg(r))[0].get("legend", []))
    marked = RunReport(path="x", run_id="x", index=0, status="complete", excerpt=r.excerpt,
                       excerpt_torn_s=[float(r.excerpt.x[10]), float(r.excerpt.x[200])])
    [ax] = _axes(plots.excerpt_svg(marked))
    assert "torn reads (2 in the excerpt)" in ax["legend"]
    assert UNIT.search(ax["x"]) and UNIT.search(ax["y"])
