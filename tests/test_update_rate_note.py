"""``update_rate_mean_repeats`` (payload ÷ 24·mean repeats) is checked against the phase-connected
``update_rate``: when they disagree beyond their standard errors the run gets a note qualifying
the mean-repeats number (report.html, report.json ``notes`` and the metric's ``caveats``)."""

from __future__ import annotations

import numpy as np
import pytest

from benchctl.analysis.rate.headline import MEAN_NOTE_PREFIX
from benchctl.analysis.rate.repeats import repeat_stats_from_histogram
from benchctl.report.compute.outcome import from_run_analysis
from tests.sim_runs import paper_bench, sim_run


def test_mean_repeats_stderr_known_answer() -> None:
    # cluster 5..7 around the mode 6: 30 runs of 5, 70 of 6 (merged 12s outside the cluster)
    st = repeat_stats_from_histogram(np.array([5, 6, 12]), np.array([30, 70, 40]), 2000)
    assert st.mean_repeats == pytest.approx(5.7)
    var = (30 * 0.7**2 + 70 * 0.3**2) / 99
    assert st.mean_repeats_stderr == pytest.approx((var / 100) ** 0.5)
    one = repeat_stats_from_histogram(np.array([6]), np.array([1]), 10)
    assert one.mean_repeats_stderr is None


def _run(coupling: bool, seconds: float = 600.0):  # type: ignore[no-untyped-def]
    ra, truth, _, _ = sim_run(paper_bench(coupling), odr=100, baud=19200, mode="burst",
                              axis="x", seconds=seconds, seed=3)
    return ra, truth


def test_interference_biases_the_mean_estimate_and_the_run_says_so() -> None:
    """ODR 100 Hz read at 19200 baud (≈ 5.93 frames per update), burst reads, the paper
    bench's interference pulse: the pulse marks the updates at one read phase, so merges of
    equal updates depend on the run length and the cluster mean is biased (≈ 0.3 %); the fit
    is not."""
    ra, truth = _run(coupling=True)
    assert ra.update_rate.update_rate_hz == pytest.approx(truth.update_rate_hz, rel=1e-5)
    assert abs(ra.effective_update_hz_mean / truth.update_rate_hz - 1) > 1e-3
    out = from_run_analysis(ra)
    notes = out.notes
    mean_notes = [n for n in notes if n.startswith(MEAN_NOTE_PREFIX)]
    assert len(mean_notes) == 1 and "the headline is the phase-connected rate" in mean_notes[0]
    assert out.caveats["update_rate_mean_repeats"] == mean_notes
    # the headline is the phase-connected fit, with its standard error
    assert out.metrics["update_rate"] == pytest.approx(truth.update_rate_hz, rel=1e-5)
    assert out.uncertainty["update_rate"].stderr == ra.update_rate.update_rate_stderr_hz


def test_no_note_when_the_mean_estimate_agrees() -> None:
    ra, truth = _run(coupling=False)
    assert ra.update_rate.update_rate_hz == pytest.approx(truth.update_rate_hz, rel=1e-5)
    notes = from_run_analysis(ra).notes
    assert not any(n.startswith(MEAN_NOTE_PREFIX) for n in notes), notes


# ------------------------------------------- issue 19, finding 7: at the analysis level

def test_headline_update_rate_is_the_phase_connected_fit() -> None:
    """The run's headline update rate is the change-instant fit with its standard error; the
    bench's formula stays beside it (integer repeats as published, mean repeats with its own
    standard error)."""
    ra, truth, _, _ = sim_run(paper_bench(False), odr=100, baud=19200, mode="burst", axis="x",
                              seconds=60, seed=4)
    assert ra.update_rate_source == "change instants"
    assert ra.update_rate_hz == ra.update_rate.update_rate_hz
    assert ra.update_rate_stderr_hz == ra.update_rate.update_rate_stderr_hz
    assert ra.update_rate_stderr_hz is not None and ra.update_rate_stderr_hz > 0
    assert abs(ra.update_rate_hz - truth.update_rate_hz) <= 4 * ra.update_rate_stderr_hz
    mean, se = ra.effective_update_hz_mean, ra.effective_update_hz_mean_stderr
    assert mean is not None and se is not None
    assert se == pytest.approx(mean * ra.repeats.mean_repeats_stderr / ra.repeats.mean_repeats)
    assert ra.effective_update_hz_mode == pytest.approx(ra.payload_bits_per_s / (24 * 6))


def test_headline_from_the_torn_events_when_reads_do_not_oversample() -> None:
    """ODR 3200 @ 100 000 baud, pair reads (skip regime): no change-instant rate; the headline
    is the torn-event update rate f_r·(k ± beat/f_r), with its standard error."""
    ra, truth, _, _ = sim_run(paper_bench(), odr=3200, baud=100000, mode="pair", axis="y",
                              n_frames=1 << 17, seed=3)
    assert not ra.update_rate.observable
    assert ra.update_rate_source == "torn events"
    assert ra.update_rate_hz == ra.update_rate_beat_hz and ra.update_rate_stderr_hz
    assert abs(ra.update_rate_hz - truth.update_rate_hz) <= max(4 * ra.update_rate_stderr_hz,
                                                                1e-6 * truth.update_rate_hz)
    assert ra.effective_update_hz_mean is None and ra.effective_update_hz_mean_stderr is None


def _mean_note(ra) -> bool:  # type: ignore[no-untyped-def]
    return any(n.startswith(MEAN_NOTE_PREFIX) for n in ra.notes)


@pytest.mark.slow
def test_mean_repeats_bias_is_noted_by_the_analysis() -> None:
    """ODR 100 @ 19200 (≈ 5.93 frames per update), burst reads, 120 s, 10 seeds: with the
    paper bench's interference pulse the mean-repeats rate is +0.18…+0.34 % off (the issue's
    +0.22 %, unnoted) while the phase-connected rate is right to < 1e-6; RunAnalysis.notes
    says so in every run (measured 20/20 over seeds 200–219, 0/80 false notes without the
    pulse over four configurations: docs/analysis/rate.md). Without it: at most one note."""
    noted = {True: 0, False: 0}
    for coupling in (True, False):
        for seed in range(10):
            ra, truth, _, _ = sim_run(paper_bench(coupling), odr=100, baud=19200, mode="burst",
                                      axis="x", seconds=120, seed=300 + seed)
            assert ra.update_rate_hz == pytest.approx(truth.update_rate_hz, rel=1e-6)
            noted[coupling] += _mean_note(ra)
    assert noted[True] >= 9 and noted[False] <= 1, noted
