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

from benchctl.report import html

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
    assert dom.count("<svg") == page.read_text("utf-8").count("<svg") == 12
    assert len(re.findall(r"<svg[^>]*>.*?<path", dom, flags=re.S)) == 12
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
