"""Filters wired through the analysis settings, the report rows, HTML and validate."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from benchctl.analysis import AnalysisSettings, analyze_samples
from benchctl.report.compute.curves import recording_curves
from benchctl.report.compute.outcome import filter_rows
from benchctl.report.render.html import page as html
from tests.cli_helpers import run_cli

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def rec():
    rng = np.random.default_rng(11)
    fs = 100.0
    x = rng.normal(0, 300e-6 * np.sqrt(fs / 2), 360_000) + np.cumsum(
        rng.normal(0, 10e-6 / np.sqrt(fs), 360_000))
    identity = {"name": "kalman", "q_g2": 1e-12, "r_g2": 0.0, "label": "identity"}
    s = AnalysisSettings(filters=(identity, {"name": "kalman", "from_fit": True}))
    return analyze_samples(x, fs, settings=s)


def test_each_filter_is_analysed_like_the_record(rec) -> None:
    assert rec.filtered[0].label == "identity"
    ident, kal = (f.analysis for f in rec.filtered)
    assert ident.density_band_hz == rec.density_band_hz
    for name, t in rec.fit.terms.items():  # identity: every term unchanged within 1e-9
        u = ident.fit.terms[name]
        assert u.supported == t.supported
        for key in ("value", "low", "high", "upper_bound"):
            a, b = getattr(t, key), getattr(u, key)
            assert (a is None and b is None) or a == pytest.approx(b, rel=1e-9, abs=1e-15)
    assert kal.noise_density_ug_rthz < 0.1 * rec.noise_density_ug_rthz  # low-pass: N falls


def test_report_rows_html_and_curves(rec) -> None:
    rows = filter_rows(rec)
    assert [r["label"] for r in rows] == ["raw", "identity", rows[2]["label"]]
    assert rows[1]["noise_density_ratio"] == pytest.approx(1.0, rel=1e-9)
    assert rows[1]["terms"]["N"]["ratio"] == pytest.approx(1.0, rel=1e-9)
    assert rows[2]["terms"]["N"]["ratio"] is None or rows[2]["terms"]["N"]["ratio"] < 0.5
    page = html.filters_html(rows)
    assert page.count("<tr>") == 1 + 3 and "identity" in page and "N [µg/√Hz]" in page
    c = recording_curves(rec)
    assert c["adev_filter1"].attrs["filter"] == rows[2]["label"]


def test_validate_locates_a_bad_filter_parameter(tmp_path: Path, capsys) -> None:
    camp = tmp_path / "f.yaml"
    camp.write_text((REPO / "campaigns" / "smoke.yaml").read_text()
                    + "analysis:\n  filters:\n    - {name: rls, order: -3}\n", encoding="utf-8")
    code, _, err = run_cli(["validate", str(camp)], capsys)
    assert code == 2 and err.startswith(f"{camp}:15:"), err
    assert "analysis.filters[0]" in err and "order" in err, err
