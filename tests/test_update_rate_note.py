"""``update_rate_mean_repeats`` (payload ÷ 24·mean repeats) is checked against the phase-connected
``update_rate``: when they disagree beyond their standard errors the run gets a note qualifying
the mean-repeats number (report.html, report.json ``notes`` and the metric's ``caveats``)."""

from __future__ import annotations

import numpy as np
import pytest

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
    assert any(n.startswith("update_rate_mean_repeats (") and "update_rate is not affected" in n
               for n in notes), notes
    assert out.caveats["update_rate_mean_repeats"] == [n for n in notes
                                                       if n.startswith("update_rate_mean")]
    # the headline is the phase-connected fit, with its standard error
    assert out.metrics["update_rate"] == pytest.approx(truth.update_rate_hz, rel=1e-5)
    assert out.uncertainty["update_rate"].stderr == ra.update_rate.update_rate_stderr_hz


def test_no_note_when_the_mean_estimate_agrees() -> None:
    ra, truth = _run(coupling=False)
    assert ra.update_rate.update_rate_hz == pytest.approx(truth.update_rate_hz, rel=1e-5)
    notes = from_run_analysis(ra).notes
    assert not any(n.startswith("update_rate_mean_repeats") for n in notes), notes
