"""report.html in headless Debian chromium: plots and tables render, the page logs no errors.

The harness loads a local file with the network off (``--disable-background-networking``,
no proxy is needed: a self-contained page fetches nothing), dumps the DOM after load and
collects chromium's console log lines (``--enable-logging=stderr``: ``INFO:CONSOLE``).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import pytest
from test_report_render import synthetic_report

from benchctl.report.render.html import page as html

CHROMIUM = Path("/usr/bin/chromium")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--enable-logging=stderr", "--v=0", "--dump-dom"]

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(not (CHROMIUM.exists() or shutil.which("chromium"))
                       and os.environ.get("BENCHCTL_REQUIRE_TOOLS") != "1",
                       reason="Debian chromium (/usr/bin/chromium) is not installed"),
]


@dataclass
class PageLoad:
    dom: str
    console: list[str]  # console messages (any level) the page produced
    errors: list[str]  # failed loads and page errors chromium reported


def load_page(page: Path, profile_dir: Path) -> PageLoad:
    """Load ``page`` in headless chromium; return the DOM after load and the console lines."""
    exe = str(CHROMIUM) if CHROMIUM.exists() else str(shutil.which("chromium"))
    proc = subprocess.run(
        [exe, *FLAGS, f"--user-data-dir={profile_dir}", page.resolve().as_uri()],
        capture_output=True, text=True, timeout=120, check=False,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    log = proc.stderr.splitlines()
    console = [ln for ln in log if ":CONSOLE" in ln]
    errors = [ln for ln in log if re.search(r"net::ERR_|Failed to load|Uncaught|Refused to", ln)]
    return PageLoad(proc.stdout, console, errors)


def _axes_of(svg_tag: str) -> list[dict]:
    import json

    m = re.search(r'data-axes="([^"]*)"', svg_tag)
    assert m, svg_tag[:200]
    return json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))


def test_harness_sees_console_errors_and_failed_loads(tmp_path: Path) -> None:
    """Positive control: the checks below would catch a page that logs or fetches."""
    bad = tmp_path / "bad.html"
    bad.write_text("<!DOCTYPE html><html><body><img src='missing.png'>"
                   "<script>console.error('boom-' + 6*7)</script></body></html>")
    res = load_page(bad, tmp_path / "profile")
    assert any("boom-42" in ln for ln in res.console)
    assert "<img" in res.dom


def test_report_html_renders_without_errors(tmp_path: Path) -> None:
    report = synthetic_report()
    page = html.write_html(report, tmp_path / "report.html")
    res = load_page(page, tmp_path / "profile")
    assert res.console == []
    assert res.errors == []
    dom = res.dom
    # the browser parsed every inline SVG as SVG (with its drawn paths) and every table
    assert dom.count("<svg") == page.read_text("utf-8").count("<svg") == 13
    assert len(re.findall(r"<svg[^>]*>.*?<path", dom, flags=re.S)) == 13
    assert '<table class="summary">' in dom and '<table class="failures">' in dom
    assert dom.count('<table class="metrics">') == len(report.good_runs)
    for r in report.runs:
        assert r.run_id in dom


def test_pipeline_report_html_renders_without_errors(tmp_path: Path) -> None:
    """report.html as `benchctl report` writes it (run files -> pipeline -> page)."""
    from test_report_fixtures import make_results_dir

    from benchctl.report import service

    d = make_results_dir(tmp_path / "res", [
        {"n_frames": 20_000, "baud": 104000},
        {"n_frames": 20_000, "baud": 105600, "seed": 2},
        {"n_frames": 10, "status": "aborted", "error": "interrupted by SIGINT"},
    ])
    report, _ = service.build_report(d, jobs=2)
    service.write_outputs(report)
    res = load_page(d / "report.html", tmp_path / "profile")
    assert res.console == [] and res.errors == []
    n_svg = res.dom.count("<svg")
    assert n_svg >= 2 * 3 + 2  # 3 per analysed run + at least rate-vs-ODR and beat-vs-baud
    assert 'data-plot="beat"' in res.dom and 'data-plot="psd"' in res.dom
    assert "interrupted by SIGINT" in res.dom
    assert res.dom.count('<table class="metrics">') == 2
    # the simulated-bench banner and the provenance block (issue 21)
    assert re.search(r'<p class="banner" data-simulated="yes"[^>]*><b>Simulated bench</b>',
                     res.dom)
    assert '<table class="provenance">' in res.dom and '<table class="settings">' in res.dom
    assert '<td class="t">data from</td><td class="t">simulated</td>' in res.dom


def test_variant_report_links_to_the_campaigns_report_in_chromium(tmp_path: Path) -> None:
    """A report of some runs is written to reports/<id>/ and its page links to the default
    report, which chromium finds (the link is relative to the variant page)."""
    from test_report_fixtures import make_results_dir

    from benchctl.report import service
    from benchctl.report.compute.options import make_selection

    d = make_results_dir(tmp_path / "res", [{"n_frames": 20_000, "baud": 104000},
                                            {"n_frames": 20_000, "baud": 105600, "seed": 2}])
    for sel in (None, make_selection("1", None)):
        report, _ = service.build_report(d, jobs=1, selection=sel)
        written = service.write_outputs(report)
    variant = written[0].parent / "report.html"
    probe = variant.with_name("probe.html")  # the page plus a fetch of the linked report
    probe.write_text(variant.read_text("utf-8").replace("</body>", (
        "<script>var a=document.querySelector('p.variant a');"
        "document.body.setAttribute('data-parent',a.href)</script></body>")), encoding="utf-8")
    res = load_page(variant, tmp_path / "profile")
    assert res.console == [] and res.errors == []
    assert 'data-simulated="yes"' in res.dom and '<p class="variant"' in res.dom
    res = load_page(probe, tmp_path / "profile2")
    href = re.search(r'data-parent="([^"]+)"', res.dom).group(1)
    assert href == (d / "report.html").resolve().as_uri()


def test_demo_report_in_chromium(tmp_path: Path) -> None:
    """The README's main job (campaigns/baud_sweep.yaml on the simulator, then its report):
    no console errors; every plot labels both axes with a unit; the summary fits 1400 px; the
    campaign overlays and each run's linear comb panel are there."""
    import json
    import sys

    repo = Path(__file__).resolve().parents[1]
    out = tmp_path / "results"
    for args in (["run", "campaigns/baud_sweep.yaml", "--out", str(out)],
                 ["report", str(out / "baud_sweep" / "latest")]):
        proc = subprocess.run([sys.executable, "-m", "benchctl", *args], cwd=repo,
                              capture_output=True, text=True, timeout=600, check=False)
        assert proc.returncode == 0, proc.stderr[-2000:]
    page = (out / "baud_sweep" / "latest" / "report.html").resolve()
    probe = tmp_path / "probe.html"  # the page plus lines measuring the summary and figures
    probe.write_text(page.read_text("utf-8").replace("</body>", (
        "<script>document.body.setAttribute('data-summary-width',"
        "document.querySelector('table.summary').getBoundingClientRect().right);"
        "var w=document.querySelector('figure[data-plot=waterfall] svg');"
        "document.body.setAttribute('data-waterfall-width',w.getBoundingClientRect().width);"
        "document.body.setAttribute('data-waterfall-right',w.getBoundingClientRect().right)"
        "</script></body>")), encoding="utf-8")
    res = load_page(page, tmp_path / "profile")
    assert res.console == [] and res.errors == []
    svgs = re.findall(r"<svg[^>]*>", res.dom)
    assert len(svgs) >= 11 * 4
    for tag in svgs:
        m = re.search(r'data-axes="([^"]*)"', tag)
        assert m, tag[:200]
        for ax in json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&")):
            assert re.search(r"\[[^\]]+\]", ax["x"]) and re.search(r"\[[^\]]+\]", ax["y"]), ax
    for tag in svgs:  # every colour bar is labelled with its unit too
        m = re.search(r'data-colorbars="([^"]*)"', tag)
        for label in json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&")):
            assert re.search(r"\[[^\]]+\]", label), label
    for kind in ("overlay-adev", "overlay-asd", "comb", "waterfall"):
        assert f'data-plot="{kind}"' in res.dom, kind
    # the waterfall: one raster row per run, the predicted teeth, its dB colour bar
    fig = re.search(r'<figure class="plot" data-plot="waterfall">(.*?)</figure>', res.dom, re.S)
    tag = re.search(r"<svg[^>]*>", fig.group(1)).group(0)
    axes = _axes_of(tag)
    assert axes[0]["y"] == "usart_baud [bit/s], one row per run"
    assert axes[0]["legend"] == [
        "predicted comb teeth: k × expected read-synchronous spacing (expected_peak_spacing)"]
    assert "ASD [dB re 1 µg/√Hz]" in tag and "<image" in fig.group(1)
    assert "runs 4: predicted teeth not drawn" in res.dom  # 0.62 Hz: below 3 bins
    # comb spacing vs baud with its residual panel
    fig = re.search(r'<figure class="plot" data-plot="beat">(.*?)</figure>', res.dom, re.S)
    axes = _axes_of(re.search(r"<svg[^>]*>", fig.group(1)).group(0))
    assert [a["y"] for a in axes] == ["comb spacing [Hz]", "measured / predicted [1]"]
    assert "measured / predicted (±1σ), ODR 3200 Hz" in axes[1]["legend"]
    # the ADEV overlay is keyed to the baud by its colour bar, with CI bands
    fig = re.search(r'<figure class="plot" data-plot="overlay-adev">(.*?)</figure>', res.dom,
                    re.S)
    tag = re.search(r"<svg[^>]*>", fig.group(1)).group(0)
    assert "usart_baud [bit/s]" in tag
    assert "its confidence interval (band)" in _axes_of(tag)[0]["legend"]
    assert res.dom.count('data-plot="comb"') == 11
    assert 'data-simulated="yes"' in res.dom  # the simulator's data are labelled as such
    assert '<td class="t">firmware (*IDN?)</td><td class="t">benchctl-sim ' in res.dom
    exe = str(CHROMIUM) if CHROMIUM.exists() else str(shutil.which("chromium"))
    proc = subprocess.run([exe, *FLAGS, "--window-size=1400,1000",
                           f"--user-data-dir={tmp_path / 'p2'}", probe.as_uri()],
                          capture_output=True, text=True, timeout=120, check=False)
    width = float(re.search(r'data-summary-width="([0-9.]+)"', proc.stdout).group(1))
    assert width <= 1400, width
    # campaign figures are sized to the page: wide, and inside the window
    wf_width = float(re.search(r'data-waterfall-width="([0-9.]+)"', proc.stdout).group(1))
    wf_right = float(re.search(r'data-waterfall-right="([0-9.]+)"', proc.stdout).group(1))
    assert wf_width >= 900 and wf_right <= 1400, (wf_width, wf_right)


def test_mismatch_campaign_report_in_chromium(tmp_path: Path) -> None:
    """campaigns/mismatch.yaml on the simulator, its report of the five interference-off burst
    runs (one per f_r/f_u, 0.28 … 5.9): the k′/k figure is there, parsed as SVG with its three
    panels labelled with units, and the page logs no errors."""
    import json
    import sys

    repo = Path(__file__).resolve().parents[1]
    out = tmp_path / "results"
    latest = out / "mismatch" / "latest"
    for args in (["run", "campaigns/mismatch.yaml", "--out", str(out)],
                 ["report", str(latest), "--only", "3,7,11,15,19"]):
        proc = subprocess.run([sys.executable, "-m", "benchctl", *args], cwd=repo,
                              capture_output=True, text=True, timeout=600, check=False)
        assert proc.returncode == 0, proc.stderr[-2000:]
    variants = sorted((latest / "reports").glob("*/report.html"))  # a selection: a variant
    assert len(variants) == 1, variants
    res = load_page(variants[0], tmp_path / "profile")
    assert res.console == [] and res.errors == []
    fig = re.search(r'<figure class="plot" data-plot="mismatch">(.*?)</figure>', res.dom, re.S)
    assert fig, "no mismatch figure"
    tag = re.search(r"<svg[^>]*>", fig.group(1))
    assert tag and "<path" in fig.group(1)
    m = re.search(r'data-axes="([^"]*)"', tag.group(0))
    assert m
    axes = json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))
    assert [a["title"].split(":")[0] for a in axes] == [
        "band noise density", "N (velocity random walk)", "K (acceleration random walk)"]
    assert all(a["y"] == "k′/k [1]" for a in axes)
    assert all(a["x"] == "read/update ratio f_r/f_u [1]" for a in axes)
    assert any(t.startswith("law, ODR 800") for t in axes[0]["legend"])
    assert "referred to the sensor / truth (±1σ)" in axes[1]["legend"]
