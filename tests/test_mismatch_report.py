"""The referral in the run analysis and the report (analysis/mismatch/run.py,
report/compute/mismatch): white updates read by a zero-order hold at a known ratio (own
generator), analysed by ``analyze_run``; the referred N comes back to the truth, the report
names it with its interval and caveats, and the cases the referral cannot handle say so."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from benchctl.analysis import analyze_run
from benchctl.analysis.mismatch.run import LINES_WITHHELD, PROFILE_RATE_REL_SE, refer_run
from benchctl.report.compute.mismatch.campaign import mismatch_campaign, truth_of
from benchctl.report.compute.outcome import from_run_analysis
from benchctl.report.model import RunReport, Uncertainty
from benchctl.report.render.plots.mismatch import mismatch_svg

LSB_PER_G = 256.0
SIGMA_LSB = 12.0  # white update noise, LSB rms
F_U = 1000.0


def _held(ratio: float, n_frames: int, seed: int) -> np.ndarray:
    """int16 frames: white updates at F_U read at ratio·F_U (frame k holds update ⌊φ + k/r⌋)."""
    rng = np.random.default_rng(seed)
    idx = np.floor(0.37 + np.arange(n_frames) / ratio).astype(np.int64)
    updates = np.round(rng.normal(0.0, SIGMA_LSB, idx[-1] + 1))
    return updates[idx].astype(np.int16)


def _truth_n() -> float:
    """N (g/√Hz) of the rounded update sequence: (σ² + 1/12) LSB² per update."""
    return math.sqrt((SIGMA_LSB**2 + 1.0 / 12.0) / F_U) / LSB_PER_G


def _analyse(ratio: float, *, read_mode: str | None = "burst", predicted: float | None = F_U,
             n_frames: int = 120_000, seed: int = 1):
    s = _held(ratio, n_frames, seed)
    f_r = ratio * F_U
    return analyze_run(s, lsb_per_g=LSB_PER_G, frames=s.size,
                       ticks=round(s.size / f_r * 1e6), tick_hz=1e6,
                       update_rate_predicted_hz=predicted, nominal_odr_hz=F_U,
                       read_mode=read_mode)  # type: ignore[arg-type]


@pytest.mark.parametrize("ratio", [0.556, 2.224])
def test_analyze_run_refers_n_to_the_truth(ratio: float) -> None:
    ra = _analyse(ratio)
    ref = ra.referral
    assert ref is not None and ref.valid
    n = ref.referred.values["N"]
    assert n.value is not None and n.low is not None and n.high is not None
    truth = _truth_n()
    assert n.value == pytest.approx(truth, rel=0.05)
    assert n.low - 3 * (n.value - n.low) <= truth <= n.high + 3 * (n.high - n.value)
    as_sampled = ra.recording.fit.terms["N"].value
    if ratio < 1:  # skip: decimated white noise is √(f_u/f_r) higher, measured not the truth
        assert as_sampled == pytest.approx(truth / math.sqrt(ratio), rel=0.05)
        assert ref.update_rate_source == "profile"  # burst skip: f_u not measurable
        assert any(f"known to {100 * PROFILE_RATE_REL_SE:.0f} %" in t for t in ref.notes)
    else:  # hold: measured from the change instants
        assert ref.update_rate_source == "measured"
    assert ref.referred.regime == ("skip" if ratio < 1 else "hold")


def test_report_names_the_referred_metrics_with_intervals_and_caveats() -> None:
    out = from_run_analysis(_analyse(0.556))
    for name in ("noise_density_sensor", "velocity_random_walk_sensor"):
        u = out.uncertainty[name]
        assert u.kind == "interval" and u.low < out.metrics[name] < u.high
        assert any("large mismatch correction" in c for c in out.caveats[name])
    assert out.metrics["mismatch_regime"] == -1
    assert out.metrics["mismatch_ratio"] == pytest.approx(0.556, rel=1e-3)
    assert out.uncertainty["mismatch_ratio"].kind == "stderr"
    f = out.metrics["mismatch_factor_velocity_random_walk"]
    assert f == pytest.approx(math.sqrt(1 / 0.556), rel=0.02)
    assert out.uncertainty["mismatch_factor_velocity_random_walk"].stderr > 0
    # the referred value is the as-sampled one over the factor
    assert out.metrics["velocity_random_walk_sensor"] == pytest.approx(
        out.metrics["velocity_random_walk"] / f, rel=1e-9)


def test_no_read_mode_no_referral() -> None:
    ra = _analyse(0.556, read_mode=None, n_frames=40_000)
    assert ra.referral is None
    assert "velocity_random_walk_sensor" not in from_run_analysis(ra).metrics


def test_unresolved_update_rate_refers_nothing_and_says_so() -> None:
    ra = _analyse(0.556, predicted=None, n_frames=40_000)
    ref = ra.referral
    assert ref is not None and ref.update_rate_source is None
    assert all(v.value is None for v in ref.referred.values.values())
    out = from_run_analysis(ra)
    assert out.metrics["velocity_random_walk_sensor"] is None
    assert "velocity_random_walk_sensor" not in out.uncertainty
    assert any("update rate unresolved" in c for c in out.caveats["velocity_random_walk_sensor"])


def test_lines_withhold_the_referred_values_but_keep_the_factor() -> None:
    ra = _analyse(0.556, n_frames=40_000)
    rec = replace(ra.recording, comb=replace(ra.recording.comb, found=True))
    ref = refer_run(rec, frame_rate_hz=ra.frame_rate_hz, update_rate_hz=None,
                    update_rate_stderr_hz=None, update_rate_predicted_hz=F_U,
                    read_mode="burst", n_torn=0, torn_repaired=True, latch_offset_s=0.0)
    assert ref is not None and not ref.valid and ref.notes[0] == LINES_WITHHELD
    out = from_run_analysis(replace(ra, recording=rec, referral=ref))
    assert out.metrics["velocity_random_walk_sensor"] is None
    assert out.metrics["noise_density_sensor"] is None
    assert out.metrics["mismatch_factor_velocity_random_walk"] == pytest.approx(
        math.sqrt(1 / 0.556), rel=0.02)
    assert any(LINES_WITHHELD in c for c in out.caveats["velocity_random_walk_sensor"])


def _run(index: int, ratio: float, odr: float = 3200.0) -> RunReport:
    n, k = 205.0, 5000.0
    metrics = {"mismatch_ratio": ratio, "predicted_update_rate": 0.972 * odr, "duration": 10.0,
               "velocity_random_walk": n / math.sqrt(ratio), "noise_density": 290 / ratio**0.5,
               "acceleration_random_walk": k, "velocity_random_walk_sensor": n}
    unc = {m: Uncertainty("interval", low=0.98 * v, high=1.02 * v, confidence=0.683)
           for m, v in metrics.items() if m not in ("mismatch_ratio", "duration")}
    bench = {"simulator": {"sensor": {"noise": {"y": {"white_ug_rthz": 290.0,
                                                      "random_walk_ug_rts": k}}}}}
    return RunReport(path=f"/r/{index}.h5", run_id=f"r{index}", index=index, status="complete",
                     settings={"odr_hz": odr, "axis": "y", "range_g": 2, "full_res": True,
                               "read_mode": "burst"},
                     metrics=metrics, uncertainty=unc, bench=bench)  # type: ignore[arg-type]


def test_campaign_figure_needs_three_ratios_and_draws_the_law() -> None:
    settings = {"nperseg": 1024}
    assert mismatch_campaign([_run(0, 0.3), _run(1, 0.55)], settings) is None
    runs = [_run(0, 0.3), _run(1, 0.55), _run(2, 0.9)]
    data = mismatch_campaign(runs, settings)
    assert data is not None and len(data.curves) == 1
    curve = data.curves[0]
    assert curve.ratio.min() == pytest.approx(0.3) and curve.ratio.max() == pytest.approx(0.9)
    # skip: the law's N'/N is √(f_u/f_r) (rounding and K barely move it)
    assert curve.k_ratio["velocity_random_walk"][0] == pytest.approx(math.sqrt(1 / 0.3),
                                                                     rel=0.01)
    truth = truth_of(runs[0])
    assert truth is not None and truth["velocity_random_walk"] > 290 / math.sqrt(2)
    p = next(p for p in data.points if p.quantity == "velocity_random_walk" and p.run_index == 0)
    assert p.as_sampled is not None and p.referred is not None
    assert p.as_sampled[0] == pytest.approx(205 / math.sqrt(0.3) / truth["velocity_random_walk"])
    assert p.as_sampled[1] < p.as_sampled[0] < p.as_sampled[2]
    svg = mismatch_svg(data)
    assert svg is not None and svg.startswith("<svg") and "f_r/f_u [1]" in svg
    assert mismatch_campaign([replace(r, bench={}) for r in runs], settings) is None
