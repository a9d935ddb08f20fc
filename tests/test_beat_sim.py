"""The run's beat on the simulator (sim.quick_stream), end to end through analyze_run and the
report metrics: the issue's three examples, with the read-synchronous interference on and off,
the cross-check with the change-instant estimator, the prediction check, raw vs repaired."""

from __future__ import annotations

import pytest

from benchctl.analysis import AnalysisSettings
from benchctl.report.compute.outcome import from_run_analysis
from tests.sim_runs import paper_bench, sim_run


def _run(odr: float, baud: float, *, coupling: bool = True, n: int = 1 << 18,
         beat_predicted: float | None = None, settings: AnalysisSettings | None = None):  # type: ignore[no-untyped-def]
    r, truth, p, _ = sim_run(paper_bench(coupling), odr=odr, baud=baud, mode="pair", axis="y",
                             n_frames=n, seed=3, beat_predicted=beat_predicted,
                             settings=settings)
    return r, truth, p


@pytest.mark.parametrize("coupling", [True, False], ids=["interference", "no-interference"])
@pytest.mark.parametrize(("odr", "baud", "beat_hz", "regime"), [
    (3200, 100000, 107.397, "skip"),   # the torn comb said 428 Hz
    (3200, 93000, 316.909, "skip"),    # ... 23.4 Hz
    (1600, 57600, 174.530, "repeat"),  # ... 15.6 Hz = |10 f_u - 9 f_r|
    (3200, 57600, 349.059, "repeat"),  # k = 2: two updates per read
])
def test_issue_examples_on_the_simulator(odr: float, baud: float, beat_hz: float, regime: str,
                                         coupling: bool) -> None:
    r, truth, p = _run(odr, baud, coupling=coupling)
    assert truth.beat_hz == pytest.approx(beat_hz, abs=1e-3) and p.regime == regime
    assert r.beat_source == "torn-events" and not r.beat_ambiguous
    assert r.beat_hz == pytest.approx(truth.beat_hz, rel=1e-5)
    assert (r.beat_alias_order, r.beat_regime) == (p.alias_order, regime)
    assert r.update_rate_beat_hz == pytest.approx(truth.update_rate_hz, rel=1e-6)
    beat_notes = [n for n in r.notes if not n.startswith("sample-PSD comb spacing")]
    assert r.beat_agrees is True and beat_notes == []
    if coupling:  # the interference comb is at Δ or names its fold (tests/test_comb_expect.py)
        assert r.recording.comb.found and r.comb_read_synchronous is True
    m = from_run_analysis(r).metrics
    assert m["beat"] == r.beat_hz and m["beat_mismatch"] == 0
    assert m["update_rate_beat"] == pytest.approx(truth.update_rate_hz, rel=1e-6)
    assert m["update_rate"] is None  # the repeat formula needs ≥ 2 frames per update


def test_near_synchronism_repeat_side_resolves_the_sign() -> None:
    r, truth, p = _run(3200, 104000)
    assert p.regime == "repeat" and truth.beat_hz == pytest.approx(14.112, abs=1e-3)
    assert r.beat_hz == pytest.approx(truth.beat_hz, rel=1e-5)
    assert r.torn_beat.sign_source == "neighbours"
    assert r.update_rate_beat_hz == pytest.approx(truth.update_rate_hz, rel=1e-6)


def test_oversampled_cross_check_agrees() -> None:
    """ODR 800 @ 57600: 2.2 frames per update; the change-instant estimate gives the beat
    (k = 0: the update rate itself), the torn-event estimate agrees."""
    r, truth, _p = _run(800, 57600)
    assert r.beat_source == "update-rate estimate" and r.beat_alias_order == 0
    assert r.beat_hz == pytest.approx(truth.update_rate_hz, rel=1e-6)
    assert r.update_rate_beat_hz == pytest.approx(r.update_rate.update_rate_hz, rel=1e-6)
    assert r.beat_agrees is True
    assert [n for n in r.notes if not n.startswith("sample-PSD comb spacing")] == []


def test_disagreement_with_the_prediction_is_flagged() -> None:
    """The old definition |f_r - f_u| (1380.7 Hz at ODR 3200 @ 57600, k = 2) as 'prediction'."""
    r, truth, _ = _run(3200, 57600, beat_predicted=abs(1729.73 - 3110.4))
    assert r.beat_hz == pytest.approx(truth.beat_hz, rel=1e-5)
    assert r.beat_agrees is False
    assert any("disagrees with the predicted" in n for n in r.notes)
    out = from_run_analysis(r)
    assert out.metrics["beat_mismatch"] == 1
    assert any("disagrees with the predicted" in n for n in out.notes)


def test_raw_and_repaired_are_both_reported() -> None:
    r, _, _ = _run(3200, 93000, n=1 << 17)
    raw, rep = r.recording_raw, r.recording
    assert raw is not None and raw is not rep
    assert raw.noise_density_ug_rthz > 3 * rep.noise_density_ug_rthz  # torn spikes kept
    m = from_run_analysis(r)
    assert m.metrics["noise_density"] == rep.noise_density_ug_rthz
    assert m.metrics["noise_density_raw"] == raw.noise_density_ug_rthz
    assert m.metrics["adev_min_raw"] > m.metrics["adev_min"]
    assert "ADEV raw (torn spikes kept)" in m.adev_fits_ug
    off = _run(3200, 93000, n=1 << 17, settings=AnalysisSettings(analyse_raw=False))[0]
    assert off.recording_raw is None
    assert "noise_density_raw" not in from_run_analysis(off).metrics
