"""The before/after verdict of a term (filters.change), the settling τ, the model-free bound
and where a fit shows each term (analysis.filtered) — each on constructed inputs."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from benchctl.analysis.allan.deviation import allan
from benchctl.analysis.filtered import scaled_change, term_bound, term_homes
from benchctl.analysis.filters import filter_response, parse_filter_arg
from benchctl.analysis.filters.change import (
    BY_RATIO,
    CHANGED,
    NOT_RESOLVED,
    REMOVED,
    UNCHANGED,
    bound_side,
    compare,
    side,
)
from benchctl.analysis.filters.response import settled_from


def _value(v: float, lo: float, hi: float):
    return side(SimpleNamespace(supported=True, value=v, low=lo, high=hi, upper_bound=None),
                1.0, 100.0, "test")


def _bound(u: float | None):
    return bound_side(u, 1.0, 100.0, "test")


def test_both_supported_ratio_by_interval_arithmetic() -> None:
    c = compare("K", "g/√s", _value(10.0, 8.0, 12.0), _value(11.0, 9.0, 13.0))
    assert c.status == UNCHANGED
    assert c.ratio == pytest.approx(1.1)
    assert c.ratio_low == pytest.approx(9.0 / 12.0)  # after.low / before.high
    assert c.ratio_high == pytest.approx(13.0 / 8.0)  # after.high / before.low
    up = compare("K", "g/√s", _value(10.0, 9.0, 11.0), _value(15.0, 12.0, 18.0))
    down = compare("K", "g/√s", _value(10.0, 9.0, 11.0), _value(5.0, 4.0, 6.0))
    assert up.status == down.status == CHANGED
    assert up.ratio_low == pytest.approx(12.0 / 11.0) and up.ratio_low > 1
    assert down.ratio_high == pytest.approx(6.0 / 9.0) and down.ratio_high < 1
    # a before interval reaching 0 leaves the ratio unbounded above, never "changed" upward
    open_top = compare("K", "g/√s", _value(10.0, 0.0, 14.0), _value(30.0, 20.0, 40.0))
    assert open_top.ratio_high is None and open_top.status == CHANGED  # 20/14 > 1


def test_one_sided_bounds() -> None:
    removed = compare("N", "g/√Hz", _value(100.0, 90.0, 110.0), _bound(5.0))
    assert removed.status == REMOVED and removed.ratio is None
    assert (removed.ratio_low, removed.ratio_high) == (0.0, pytest.approx(5.0 / 90.0))
    kept = compare("N", "g/√Hz", _value(100.0, 90.0, 110.0), _bound(120.0))
    assert kept.status == NOT_RESOLVED and kept.ratio_high == pytest.approx(120.0 / 90.0)
    created = compare("R", "g/s", _bound(1.5), _value(4.0, 3.0, 5.0))
    assert created.status == CHANGED and created.ratio_low == pytest.approx(2.0)
    weak = compare("R", "g/s", _bound(1.5), _value(4.0, 0.0, 6.0))
    assert weak.status == NOT_RESOLVED
    neither = compare("Q", "g·s", _bound(2.0), _bound(1.0))
    assert neither.status == NOT_RESOLVED and neither.ratio is None
    assert neither.ratio_low is None and neither.ratio_high is None
    assert compare("Q", "g·s", _value(1.0, 0.5, 1.5), _bound(None)).status == NOT_RESOLVED


def test_a_caveat_withholds_a_change_but_not_the_null() -> None:
    why = "the fits support different terms"
    c = compare("K", "g/√s", _value(10.0, 9.0, 11.0), _value(5.0, 4.0, 6.0), why)
    assert c.status == NOT_RESOLVED and c.caveat == why and c.ratio_high < 1
    r = compare("N", "g/√Hz", _value(100.0, 90.0, 110.0), _bound(5.0), why)
    assert r.status == NOT_RESOLVED
    u = compare("K", "g/√s", _value(10.0, 8.0, 12.0), _value(10.2, 8.2, 12.2), why)
    assert u.status == UNCHANGED and u.caveat == why


def test_side_keeps_the_smaller_of_two_bounds() -> None:
    t = SimpleNamespace(supported=False, value=None, low=None, high=None, upper_bound=3.0)
    assert side(t, 1.0, 2.0, "x", bound=2.0).upper_bound == 2.0
    assert side(t, 1.0, 2.0, "x", bound=5.0).upper_bound == 3.0
    s = SimpleNamespace(supported=True, value=1.0, low=0.9, high=1.1, upper_bound=None)
    assert side(s, 1.0, 2.0, "x", bound=0.1).upper_bound is None  # a value needs no bound


def test_settled_from_finds_where_a_ratio_stops_changing() -> None:
    tau = 2.0 ** np.arange(12)
    one_pole = 1.0 - np.exp(-tau / 40.0)  # reaches 1 - 2 % at τ ≈ 156
    t, final = settled_from(tau, one_pole)
    assert t == 256.0 and final == pytest.approx(one_pole[-1])
    scaled = np.where(tau < 8, 0.2, 0.5)  # settles to a constant ≠ 1: K scaled by 0.5
    assert settled_from(tau, scaled) == (8.0, 0.5)
    late = 1.0 - np.exp(-tau / 400.0)  # still rising over the last octaves
    assert settled_from(tau, late) == (None, pytest.approx(late[-1]))
    assert settled_from(tau[:2], one_pole[:2]) == (None, None)
    with_nan = one_pole.copy()
    with_nan[3] = np.nan  # skipped, not fatal
    assert settled_from(tau, with_nan)[0] == 256.0


def test_term_bound_holds_the_true_white_noise_and_is_tight() -> None:
    fs, n_true = 100.0, 200e-6
    rng = np.random.default_rng(3)
    x = n_true * math.sqrt(fs) * rng.standard_normal((20, 200_000))
    bounds = np.array([term_bound(allan(r, fs), "N", None) for r in x])
    # simultaneous 99 % one-sided limits: the true N is below every bound here
    assert np.all(bounds >= n_true)
    assert np.all(bounds <= 1.15 * n_true)  # and the shortest τ pins it to a few %
    av = allan(x[0], fs)
    assert term_bound(av, "N", 1e9) is None  # no point in range
    # a range bound: only the chosen τ count (the longest τ bound N far more loosely)
    assert term_bound(av, "N", 100.0) > 1.3 * term_bound(av, "N", None, 1.0)


def test_term_homes_split_at_the_crossover() -> None:
    def term(v: float | None) -> SimpleNamespace:
        return SimpleNamespace(supported=v is not None, value=v)

    n, k = 200e-6, 10e-6  # white and random-walk ADEV cross at √3·N/K ≈ 34.6 s
    fit = SimpleNamespace(tau_min_s=0.01, tau_max_s=2000.0,
                          terms={"N": term(n), "B": term(None), "K": term(k)})
    tau = 2.0 ** np.arange(-6, 11)
    homes = term_homes(fit, tau)
    assert set(homes) == {"N", "K"}
    assert homes["N"] == (tau[0], 32.0) and homes["K"] == (64.0, tau[-1])
    small = SimpleNamespace(tau_min_s=0.01, tau_max_s=1000.0,
                            terms={"N": term(n), "B": term(1e-6), "K": term(k)})
    b_lo, b_hi = term_homes(small, tau)["B"]  # never the largest: the τ of its largest share
    assert b_lo == b_hi and 16.0 <= b_lo <= 64.0


def test_scaled_change_carries_the_raw_term_through_the_adev_ratio() -> None:
    """A term the settled fits cannot resolve: after = ρ × the raw term, ρ the geometric mean
    of the filtered/raw ADEV over the term's τ at or above the settled τ."""
    tau = 2.0 ** np.arange(10)
    raw = SimpleNamespace(tau_s=tau, adev_g=np.full(tau.size, 2.0))
    ratio = np.where(tau < 64, 0.3, np.where(tau < 256, 0.98, 1.0))
    filt = SimpleNamespace(tau_s=tau, adev_g=2.0 * ratio)
    own = _value(10.0, 8.0, 12.0)
    c = scaled_change(raw, filt, "K", "g/√s", own, (32.0, 512.0), 64.0)
    rho = math.exp(np.mean(np.log([0.98, 0.98, 1.0, 1.0])))  # τ 64, 128, 256, 512 only
    assert c.ratio == pytest.approx(rho)
    assert (c.after.tau_min_s, c.after.tau_max_s) == (64.0, 512.0)
    assert c.after.value == pytest.approx(10.0 * rho) and c.after.low == pytest.approx(8 * rho)
    assert c.ratio_low == pytest.approx(rho * 8 / 12) and c.ratio_high == pytest.approx(rho * 1.5)
    assert c.status == UNCHANGED and c.before is own and c.basis == BY_RATIO
    halved = scaled_change(raw, SimpleNamespace(tau_s=tau, adev_g=np.ones(tau.size)), "K",
                           "g/√s", own, (32.0, 512.0), 64.0)
    assert halved.status == CHANGED and halved.ratio_high == pytest.approx(0.5 * 1.5)
    assert scaled_change(raw, filt, "K", "g/√s", own, (32.0, 40.0), 64.0) is None  # no τ
    assert scaled_change(raw, filt, "K", "g/√s", _bound(3.0), (32.0, 512.0), 64.0) is None


def test_a_filter_passing_dc_settles_where_its_adev_is_unchanged() -> None:
    """FilterResponse.tau_settled_s: for a one-pole low-pass (DC gain 1) the ratio settles
    to 1, so it is the τ from which the ADEV is unchanged (T = 10 s at 10 Hz)."""
    r = filter_response(parse_filter_arg("kalman:q_g2=4e-11,r_g2=4e-7"), 10.0,
                        n_g_rthz=200e-6, k_g_rts=10e-6)
    assert r.tau_settled_s is not None and r.tau_settled_s == r.tau_unchanged_s
    assert r.tau_settled_s >= 5 * 10.0
    assert r.adev_ratio_settled == pytest.approx(1.0, abs=0.02)
    assert settled_from(r.tau_s, r.adev_ratio) == (r.tau_settled_s, r.adev_ratio_settled)
