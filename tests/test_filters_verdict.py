"""Terms after a filter: fitted only where the filter has settled, compared over the same τ,
called changed only when the ratio's interval excludes 1 (issue 19, finding 3).

Monte Carlo on our own numpy generator (white N + random walk K at 10 Hz, not benchctl.sim)
and the shared ADIS16405 recording (../shared/realdata, skipped only when absent)."""

from __future__ import annotations

import math
import os
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import benchctl
from benchctl.analysis import AnalysisSettings, analyze_samples
from benchctl.analysis.filtered import refit, term_changes
from benchctl.analysis.fit.ieee952 import fit_ieee952
from benchctl.report.compute.filters_campaign import campaign_filter_table
from benchctl.report.compute.outcome import filter_rows
from benchctl.report.model import RunReport
from benchctl.report.render.html.filters import campaign_filters_html, filters_html

FS = 10.0
N_TRUE = 200e-6  # g/√Hz
K_TRUE = 10e-6  # g/√s
N_SAMPLES = 1 << 16  # 1.8 h: the random walk dominates from ≈ 35 s, the filter settles ≈ 100 s
RECORDS = 200
#: a linear one-pole low-pass: q = K²/fs·4, r = N²·fs → T = √(r/q)/fs = 10 s, −3 dB ≈ 0.016 Hz
LOW_PASS = {"name": "kalman", "q_g2": 4e-11, "r_g2": 4e-7}
SHARED = Path(os.environ.get("BENCHCTL_SHARED")
              or Path(benchctl.__file__).resolve().parents[1].parent / "shared")
ADIS = SHARED / "realdata" / "adis16405_smac" / "adis16405_imu1_accel_g.csv"


def _records(count: int, seed: int) -> np.ndarray:
    """``count`` records of white noise N plus an acceleration random walk K (g)."""
    rng = np.random.default_rng(seed)
    white = N_TRUE * math.sqrt(FS) * rng.standard_normal((count, N_SAMPLES))
    walk = np.cumsum(K_TRUE / math.sqrt(FS) * rng.standard_normal((count, N_SAMPLES)), axis=1)
    return white + walk


def _rows(x: np.ndarray, *filters: Any) -> list[dict[str, Any]]:
    return filter_rows(analyze_samples(x, FS, settings=AnalysisSettings(filters=filters)))


@pytest.fixture(scope="module")
def low_pass_rows() -> list[dict[str, Any]]:
    """The low-pass filter's row of each of :data:`RECORDS` records (in batches of 50)."""
    out = []
    for b in range(RECORDS // 50):
        for x in _records(50, seed=1900 + b):
            out.append(_rows(x, LOW_PASS)[1])
    return out


@pytest.mark.slow
def test_a_linear_low_pass_rarely_changes_a_term(low_pass_rows) -> None:
    """≤ 5 % "changed K" (binomial standard error at 5 % with 200 records: 1.5 %; measured
    0 of 200, 95 % upper limit 1.5 %); every other term too. The filter passes DC: above its
    settling nothing can change."""
    counts = {n: Counter(r["terms"][n]["status"] for r in low_pass_rows)
              for n in low_pass_rows[0]["terms"]}
    print({n: dict(c) for n, c in counts.items()})
    for name, c in counts.items():
        assert c["changed"] <= 0.05 * RECORDS, (name, c)
    assert counts["N"]["removed (bound)"] == RECORDS  # white noise: hidden below settling
    # the null is decided, not only "not resolved": K is measured unchanged (200 of 200 on
    # seeds 1900–1903; the few long-τ points leave it to the ADEV ratio in ≈ 20 %)
    assert counts["K"]["unchanged"] >= 0.9 * RECORDS, counts["K"]
    assert all(r["settled_tau_s"] is not None and r["settled_tau_s"] >= 5 * 10.0
               for r in low_pass_rows)  # ≥ 5 time constants (T = 10 s)


@pytest.mark.slow
def test_the_ratio_interval_is_conservative(low_pass_rows) -> None:
    """Interval arithmetic ignores the two fits' (positive) correlation: where the two fits
    are comparable (same terms, both adequate) the point ratios of K spread far less than the
    intervals are wide, and every interval of an unchanged K holds 1."""
    k = [r["terms"]["K"] for r in low_pass_rows if r["terms"]["K"]["status"] == "unchanged"]
    assert all(t["ratio_low"] <= 1.0 <= t["ratio_high"] for t in k)
    same = [t for t in k if t["caveat"] is None]
    ratio = np.array([t["ratio"] for t in same])
    half = np.array([(t["ratio_high"] - t["ratio_low"]) / 2 for t in same])
    p16, p50, p84 = np.percentile(ratio, [16, 50, 84])
    print(f"K after/before, {ratio.size} comparable records: median {p50:.4f}, 16–84 % "
          f"{p16:.4f}–{p84:.4f}, max |r - 1| {np.max(np.abs(ratio - 1)):.4f}; median interval "
          f"half-width {np.median(half):.3f}")
    assert ratio.size >= 0.6 * RECORDS
    assert abs(p50 - 1.0) < 0.02  # the filter leaves K alone
    assert np.median(half) > 10 * (p84 - p16) / 2
    assert np.max(np.abs(ratio - 1.0)) < np.min(half)


@pytest.mark.slow
def test_a_filter_that_removes_the_random_walk_is_caught() -> None:
    """Thresholding every wavelet level also zeroes the random walk's coarse details (K
    ×0.53, docs/analysis/filters.md): it never settles, and K is reported removed (bound)."""
    rows = [_rows(x, {"name": "wavelet", "level": None})[1] for x in _records(6, seed=77)]
    status = Counter(r["terms"]["K"]["status"] for r in rows)
    print(dict(status))
    assert status["removed (bound)"] >= 5
    assert all(r["terms"]["K"]["ratio_high"] is None or r["terms"]["K"]["ratio_high"] < 1.0
               for r in rows if r["terms"]["K"]["status"] == "removed (bound)")


@pytest.mark.slow
@pytest.mark.parametrize(("gain", "k_changed"), [(0.5, 10), (0.9, 0)])
def test_the_verdict_has_power_and_a_stated_limit(gain: float, k_changed: int) -> None:
    """Power: an output ``gain`` × the record changes every term by ``gain``. ×0.5 is called
    changed for N and K in 10 of 10 records; ×0.9 for N (1σ ≈ 1.1 % over τ ≥ 1 s) but not
    for K (1σ ≈ 8.6 %: interval arithmetic calls a change only below ×(1 − σ)/(1 + σ) ≈
    ×0.84; ×0.8 was called in 8 of 10, docs/analysis/filters.md)."""
    s = AnalysisSettings()
    status: dict[str, Counter] = {}
    for x in _records(10, seed=4242):
        rec = analyze_samples(x, FS, settings=s)
        after = refit(analyze_samples(gain * x, FS, settings=s), s, 1.0)
        ref = fit_ieee952(rec.allan, terms=s.fit_terms, tau_min_s=1.0)
        for c in term_changes(rec, after, ref, 1.0):
            status.setdefault(c.name, Counter())[c.status] += 1
            if c.status == "changed":
                assert c.ratio == pytest.approx(gain, rel=1e-6)  # the fit is scale-equivariant
    print(gain, {n: dict(c) for n, c in status.items()})
    assert status["N"]["changed"] == 10
    assert status["K"]["changed"] == k_changed
    assert status["K"]["changed"] + status["K"]["unchanged"] == 10


@pytest.fixture(scope="module")
def adis_rows() -> list[list[dict[str, Any]]]:
    """report rows (raw, kalman from_fit, wavelet) of the three ADIS16405 axes."""
    if not ADIS.is_file():
        pytest.skip(f"real recording not available: {ADIS}")
    data = np.loadtxt(ADIS, delimiter=",", skiprows=1)
    settings = AnalysisSettings(filters=({"name": "kalman", "from_fit": True},
                                         {"name": "wavelet"}))
    return [filter_rows(analyze_samples(data[:, k], 100.0, settings=settings))
            for k in range(3)]


@pytest.mark.slow
def test_adis16405_kalman_from_fit_leaves_k_unchanged(adis_rows) -> None:
    """Finding 3: on main the table said K ×1.57 / ×1.67 / ×1.64 (x/y/z); the filtered/raw
    ADEV is 0.98–1.00 from 164 s on, so nothing above the settling may change. On y the few
    points above 164 s resolve K in neither fit: K is compared through the ADEV ratio there."""
    runs = []
    for k, (axis, rows) in enumerate(zip("xyz", adis_rows, strict=True)):
        runs.append(RunReport(path="", run_id=axis, index=k, status="complete", filters=rows))
        kal = rows[1]
        print(axis, {n: (t.get("status"), t["ratio"], t.get("ratio_low"), t.get("ratio_high"))
                     for n, t in kal["terms"].items()})
        K = kal["terms"]["K"]
        # fields main has too: the filter leaves K alone
        assert K["supported"] and K["ratio"] == pytest.approx(1.0, abs=0.02), (axis, K)
        # and the verdict says so, with an interval holding 1
        assert K["status"] == "unchanged", (axis, K)
        assert K["ratio_low"] < 1.0 < K["ratio_high"]
        assert K["before"]["supported"] and K["low"] <= K["value"] <= K["high"]
        assert kal["settled_tau_s"] is not None and kal["settled_tau_s"] >= 160.0
        assert kal["terms"]["N"]["status"] == "removed (bound)"
        assert all(t["status"] != "changed" for t in kal["terms"].values())
    table = campaign_filter_table(runs)
    k_entry = table[0]["terms"]["K"]
    assert k_entry["verdict"] == "unchanged"
    assert k_entry["status"] == {"changed": 0, "unchanged": 3, "removed (bound)": 0,
                                 "not resolved": 0}
    hull = k_entry["ratio_interval"]
    assert hull["low"] < 1.0 < hull["high"]
    page = campaign_filters_html(table) + filters_html(runs[1].filters)
    assert "unchanged" in page and "removed (bound)" in page and "×1.67" not in page


@pytest.mark.slow
def test_adis16405_wavelet_creates_no_rate_ramp(adis_rows) -> None:
    """Finding 3: on main the wavelet filter turned x's raw R ≤ 1.5 µg/s into a supported
    R = 4.2 µg/s (a fit of its low-passed short τ); no term may be changed by it either."""
    for axis, (raw, _, wav) in zip("xyz", adis_rows, strict=True):
        R = wav["terms"]["R"]
        assert not (R["supported"] and not raw["terms"]["R"]["supported"]), (axis, R)
        assert not (R["supported"] and not R["before"]["supported"]), (axis, R)
        assert all(t["status"] != "changed" for t in wav["terms"].values()), axis
