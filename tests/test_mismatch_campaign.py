"""Issue 22's acceptance on the simulator, through the product: ``benchctl run
campaigns/mismatch.yaml`` (all 20 runs, 60 s each; ≈ 3 s on the simulator) then the report
(``service.build_report``, ≈ 35 s on 2 cores). The truth is the stored bench's configured
noise (white 290 µg/√Hz, K 5000 µg/√s on x and y) plus the ADXL346's 1-LSB rounding.

In the skip and hold regimes, on every run whose referral is given:

* referred-to-sensor N within 5 % of the configured N and within 3 half-widths of its 1σ
  interval of the rounded sensor output;
* the as-sampled N on the mismatch law (at the truth, the run's fit τ points and terms)
  within 3 half-widths of its 1σ interval;
* referred K within 20 % of the configured K, the referred band density within 5 %.

Runs whose record has spectral lines (interference on, axis x: the read-synchronous pulse)
carry no referred value, only the note saying why, and they are the only ones without.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from benchctl.analysis.mismatch import SensorNoise, fit_taus, mismatch_law
from benchctl.analysis.mismatch.run import LINES_WITHHELD
from benchctl.bench import timing
from benchctl.report import service
from benchctl.report.compute.mismatch.campaign import truth_of
from benchctl.report.model import CampaignReport, RunReport

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> tuple[CampaignReport, Path]:
    out = tmp_path_factory.mktemp("mismatch")
    proc = subprocess.run([sys.executable, "-m", "benchctl", "run", "campaigns/mismatch.yaml",
                           "--out", str(out)], cwd=REPO, capture_output=True, text=True,
                          timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rep, _ = service.build_report(out / "mismatch" / "latest", jobs=2)
    service.write_outputs(rep)
    return rep, out / "mismatch" / "latest"


def _within(value: float, u: object, target: float, k: float = 3.0) -> bool:
    """``target`` inside ``k`` half-widths of the interval on its side of ``value``."""
    low, high = u.low, u.high  # type: ignore[attr-defined]
    half = (high - value) if target > value else (value - low)
    return abs(value - target) <= k * half


def _law_n(run: RunReport, n_out_g: float, k_g: float) -> float:
    """The law's expected as-sampled N (g/√Hz) at the truth, over the run's fit τ points."""
    m, s = run.metrics, run.settings
    f_r, f_u, n = float(m["frame_rate"]), float(m["predicted_update_rate"]), int(m["frames"])
    oversampled = (m.get("mean_repeats") or 0) >= 2
    tau = fit_taus(n, f_r, tau_min_s=4.0 / f_u if oversampled else None)
    terms = [t.name for t in run.fit_terms if t.supported and t.value is not None]
    bench = run.bench["profile"]["mcu"]
    latch = timing.pair_sampling_offset_s(float(s["spi_hz"]), float(bench["spi_cs_gap_s"]))
    law = mismatch_law(SensorNoise(N=n_out_g, K=k_g), f_r, f_u, tau_s=tau, n_frames=n,
                       fitted_terms=terms, read_mode=s["read_mode"],
                       torn_fraction=int(m["torn_reads"]) / n, latch_offset_s=latch)
    return law.expected["N"]


@pytest.mark.slow
def test_referred_n_and_k_come_back_to_the_configured_truth(
        report: tuple[CampaignReport, Path]) -> None:
    rep, _ = report
    assert len(rep.good_runs) == 20
    checked = withheld = 0
    for run in rep.good_runs:
        m, u = run.metrics, run.uncertainty
        if m["mismatch_regime"] == 0:
            continue  # near-synchronous: not part of the acceptance
        truth = truth_of(run)
        assert truth is not None
        n_cfg = 290.0 / math.sqrt(2.0)
        notes = run.caveats.get("velocity_random_walk_sensor", [])
        if any(LINES_WITHHELD in t for t in notes):
            withheld += 1
            assert run.settings["axis"] == "x", run.index  # only where the pulse is on
            assert m["velocity_random_walk_sensor"] is None
            assert m["mismatch_factor_velocity_random_walk"] is not None
            continue
        ref_n = m["velocity_random_walk_sensor"]
        assert ref_n is not None, (run.index, notes)
        assert ref_n == pytest.approx(n_cfg, rel=0.05), run.index
        assert _within(ref_n, u["velocity_random_walk_sensor"], truth["velocity_random_walk"])
        law = _law_n(run, truth["velocity_random_walk"] * 1e-6, 5000e-6) * 1e6
        n = m["velocity_random_walk"]
        assert _within(n, u["velocity_random_walk"], law), (run.index, n, law)
        assert m["acceleration_random_walk_sensor"] == pytest.approx(5000.0, rel=0.20), run.index
        assert m["noise_density_sensor"] == pytest.approx(290.0, rel=0.05), run.index
        checked += 1
    # every interference-off run is checked; of the x runs only the 0.278 skip has no lines
    assert checked >= 10 and checked + withheld == 16


@pytest.mark.slow
def test_the_report_shows_the_mismatch_figure(report: tuple[CampaignReport, Path]) -> None:
    rep, folder = report
    data = rep.mismatch
    assert data is not None
    assert len({round(p.ratio, 3) for p in data.points}) == 5
    assert len(data.curves) == 2  # ODR 3200 and 800, each over its own ratios
    page = (folder / "report.html").read_text(encoding="utf-8")
    assert page.count('data-plot="mismatch"') == 1
    assert "k′/k vs f_r/f_u" in page
