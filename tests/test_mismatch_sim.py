"""Every run of campaigns/mismatch.yaml on the simulator's truth (tests/mismatch_runs.py: the
configured white_ug_rthz and random_walk_ug_rts, analysed with the analysis functions
directly, seed = run index): the as-sampled N follows the law, the referred-to-sensor N and K
come back to the truth, and runs the law cannot describe (interference lines) say so."""

from __future__ import annotations

import math

import pytest
from mismatch_runs import Replay, campaign, replay

BENCH, RUNS, ANALYSIS = campaign()


def _z(value: float, low: float, high: float, target: float) -> float:
    """(value − target) in units of the interval's half-width on the target's side."""
    half = (high - value) if target > value else (value - low)
    return (value - target) / half


def _lines_note(r: Replay) -> bool:
    return any("spectral lines" in n for n in r.referred.notes)


@pytest.mark.slow
@pytest.mark.parametrize("index", range(len(RUNS)), ids=lambda i: (
    f"{i}-{RUNS[i].odr_hz:g}Hz-{RUNS[i].usart_baud}-{RUNS[i].axis}-{RUNS[i].read_mode}"))
def test_campaign_run_follows_the_law_and_refers_to_the_truth(index: int) -> None:
    run = RUNS[index]
    r = replay(BENCH, run, ANALYSIS, seed=index)
    fit = r.rec.fit
    assert fit is not None
    n = fit.terms["N"]
    ref_n = r.referred.values["N"]
    assert n.value is not None and n.low is not None and n.high is not None
    assert ref_n.value is not None and ref_n.low is not None and ref_n.high is not None
    law_n = r.law_at_truth.expected["N"]
    interference = run.axis == "x"  # configs/mismatch_bench.yaml: the pulse is on x only
    if r.rec.comb.found or not fit.model_adequate:
        assert _lines_note(r)  # the referral says when it can be fooled
    if interference and _lines_note(r):
        return  # lines add power the law does not describe: flagged, not checked against it
    # as-sampled N on the law (at the truth, the fit's own τ points and terms): 99.7 % interval
    assert abs(_z(n.value, n.low, n.high, law_n)) <= 3.0, (n.value, law_n)
    # referred to the sensor: within 5 % of the configured N and, at 3σ, of the rounded output
    assert ref_n.value == pytest.approx(r.n_cfg, rel=0.05)
    assert abs(_z(ref_n.value, ref_n.low, ref_n.high, r.n_out)) <= 3.0
    dens = r.referred.values["density"]
    assert dens.value is not None
    assert dens.value * 1e-6 == pytest.approx(math.sqrt(2.0) * r.n_cfg, rel=0.05)
    if r.referred.regime in ("skip", "hold"):
        ref_k = r.referred.values.get("K")
        assert ref_k is not None and ref_k.value is not None
        assert ref_k.value == pytest.approx(r.k_cfg, rel=0.20)
    if not r.update_rate_measured:
        assert any("bench profile" in m for m in r.referred.notes)


@pytest.mark.slow
def test_interference_in_the_hold_regime_is_flagged() -> None:
    """x at ODR 800 / 57600 baud (f_r/f_u 2.22): the read-synchronous pulse hits 2.8 % of the
    updates with 15 mg — +18 % of white power that the law does not describe. The referred N is
    then high, and the referral says so."""
    index = next(i for i, r in enumerate(RUNS) if (r.odr_hz, r.usart_baud, r.axis, r.read_mode)
                 == (800, 57600, "x", "burst"))
    r = replay(BENCH, RUNS[index], ANALYSIS, seed=index)
    ref_n = r.referred.values["N"].value
    assert ref_n is not None and ref_n > 1.05 * r.n_out
    assert r.rec.comb.found and _lines_note(r)
