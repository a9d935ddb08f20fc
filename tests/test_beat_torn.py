"""Torn-event beat (benchctl.analysis.beat.estimate) on data from an independent generator.

The generator below shares no code with the simulator or the estimator: sensor updates at
f_u = 0.972 × ODR with white noise about the 0x00/0xFF boundary, pair-mode reads at the frame
rate baud / 33.3 (BRR-rounded) latching the low byte 8.1 µs before the high byte. The beat is
|f_u − k·f_r|, k = round(f_u / f_r) — computed here from the generator's own rates.
"""

from __future__ import annotations

import numpy as np
import pytest

from benchctl.analysis import estimate_torn_beat, torn_indices
from benchctl.analysis.beat.estimate import alias_candidates, allowed_folds

LATCH_S = 16 / 2.25e6 + 1e-6  # DATAx0 -> DATAx1: one 2-byte SPI transaction + CS gap


def pair_stream(odr: float, baud: float, n: int, seed: int = 0, sigma: float = 3.0,
                offset: float = -0.5, clock: float = 0.972):  # type: ignore[no-untyped-def]
    """(int16 samples, f_r, f_u, beat, k) of ``n`` pair-mode reads."""
    rng = np.random.default_rng(seed)
    f_u = clock * odr
    f_r = 72e6 / round(72e6 / baud) / 33.3
    t_lo = rng.uniform(0.0, 1.0 / f_u) + np.arange(n) / f_r
    n_lo = np.floor(t_lo * f_u).astype(np.int64)
    n_hi = np.floor((t_lo + LATCH_S) * f_u).astype(np.int64)
    vals = np.round(offset + sigma * rng.standard_normal(int(n_hi[-1]) + 2)).astype(np.int64)
    word = (vals[n_lo] & 0xFF) | (vals[n_hi] & 0xFF00)
    k = int(np.floor(f_u / f_r + 0.5))
    return word.astype(np.uint16).view(np.int16), f_r, f_u, abs(f_u - k * f_r), k


def _estimate(odr: float, baud: float, n: int, seed: int = 0, **kw):  # type: ignore[no-untyped-def]
    s, f_r, f_u, beat, k = pair_stream(odr, baud, n, seed, **kw)
    b = estimate_torn_beat(torn_indices(s), s.size, f_r, nominal_odr_hz=odr, samples=s)
    return b, f_r, f_u, beat, k


def test_grid_odr_by_baud_beats_1_to_40_percent() -> None:
    """ODR 800/1600/3200 × 57600…230400 baud: every beat within 0.5 % or flagged (here: none
    flagged, all within 1e-5), alias order and update rate right."""
    seen = 0
    for odr in (800, 1600, 3200):
        for baud in range(57600, 230401, 4800):
            s, f_r, f_u, beat, k = pair_stream(odr, baud, 1 << 17, seed=baud)
            if not 0.01 <= beat / f_r <= 0.40:
                continue
            seen += 1
            b = estimate_torn_beat(torn_indices(s), s.size, f_r, nominal_odr_hz=odr, samples=s)
            where = f"ODR {odr} @ {baud}: {b.reason}"
            assert b.found and not b.ambiguous, where
            assert b.beat_hz == pytest.approx(beat, rel=1e-5), where
            assert b.alias_order == k, where
            assert b.update_rate_hz == pytest.approx(f_u, rel=1e-6), where
            assert b.regime == ("oversampled" if k == 0 else "repeat" if f_u < k * f_r
                                else "skip"), where
    assert seen >= 60


@pytest.mark.parametrize("sigma", [0.3, 3.0])
def test_near_synchronism_both_signs(sigma: float) -> None:
    """3200 Hz around the read-rate match (beat 0.02–3.6 % of f_r, both regimes): the window
    admits f_u = f_r(1 ± y); the neighbour test picks the sign — or says it cannot."""
    resolved = 0
    for baud in range(100000, 108001, 400):
        b, f_r, f_u, beat, _k = _estimate(3200, baud, 1 << 18, seed=baud, sigma=sigma)
        assert b.found and not b.ambiguous, b.reason
        assert b.beat_hz == pytest.approx(beat, rel=2e-4 if beat / f_r < 0.005 else 1e-5)
        assert len(b.alias_update_rates_hz) == 2  # the window alone cannot tell
        if b.update_rate_hz is not None:
            resolved += 1
            assert b.update_rate_hz == pytest.approx(f_u, rel=1e-6), b.reason
            assert b.sign_source == "neighbours"
        else:
            assert "alias ambiguous" in b.flags and "update rate ambiguous" in b.reason
    assert resolved >= 18


@pytest.mark.parametrize(("odr", "baud", "beat_hz", "regime"), [
    (3200, 100000, 107.397, "skip"),   # was 428 Hz (3rd harmonic's mirror)
    (3200, 93000, 316.909, "skip"),    # was 23.4 Hz
    (1600, 57600, 174.530, "repeat"),  # was 15.6 Hz = |10 f_u - 9 f_r|
])
def test_issue_examples(odr: float, baud: float, beat_hz: float, regime: str) -> None:
    b, _f_r, f_u, beat, _k = _estimate(odr, baud, 1 << 18)
    assert beat == pytest.approx(beat_hz, abs=1e-3)
    assert b.beat_hz == pytest.approx(beat, rel=1e-6)
    assert (b.alias_order, b.regime) == (1, regime)
    assert b.update_rate_hz == pytest.approx(f_u, rel=1e-7)
    # the harmonics are nearly as strong, but the fundamental is the most coherent fold
    assert b.competing_beats_hz and min(b.competing_coherence) < b.coherence
    assert b.coherence > 0.99 and min(b.harmonic_coherence) > 0.9


def test_no_nominal_odr_gives_the_beat_but_not_the_alias() -> None:
    s, f_r, _f_u, beat, _ = pair_stream(3200, 93000, 1 << 17)
    b = estimate_torn_beat(torn_indices(s), s.size, f_r, samples=s)
    assert b.beat_hz == pytest.approx(beat, rel=1e-6)
    assert b.update_rate_hz is None and b.alias_order is None
    assert "no nominal ODR" in b.flags


def test_wrong_nominal_odr_never_gives_a_confident_wrong_beat() -> None:
    """Configured 1600 Hz but the sensor runs at 0.972 × 3200: no alias of the true beat lies
    in the window; whatever line is found there is flagged."""
    s, f_r, _f_u, beat, _ = pair_stream(3200, 93000, 1 << 17)
    b = estimate_torn_beat(torn_indices(s), s.size, f_r, nominal_odr_hz=1600, samples=s)
    if b.found and not b.ambiguous:
        assert b.beat_hz == pytest.approx(beat, rel=1e-3)
    else:
        assert b.flags and b.reason


def test_random_events_and_few_events_give_no_beat() -> None:
    rng = np.random.default_rng(3)
    n = 1 << 18
    idx = np.sort(rng.choice(n, 3000, replace=False))
    b = estimate_torn_beat(idx, n, 3000.0, nominal_odr_hz=3200)
    assert not b.found and b.beat_hz is None and "not significant" in b.flags
    b = estimate_torn_beat(idx[:10], n, 3000.0, nominal_odr_hz=3200)
    assert not b.found and "torn reads" in b.reason


def test_phase_condition_events_with_a_wide_window() -> None:
    """Torn events straight from the phase condition frac(k·x + φ0) ∈ W (no bytes), a window
    of 30 % thinned to 20 %: harmonics weaker, fundamental still found; without samples the
    sign cannot be tested near synchronism."""
    rng = np.random.default_rng(7)
    n, f_r, f_u = 1 << 17, 3000.0, 0.972 * 3200
    x = f_u / f_r
    phase = np.mod(0.31 + np.arange(n) * x, 1.0)
    idx = np.flatnonzero((phase > 0.7) & (rng.random(n) < 0.2))
    b = estimate_torn_beat(idx, n, f_r, nominal_odr_hz=3200)
    assert b.beat_hz == pytest.approx(abs(f_u - f_r), rel=1e-6)
    assert max(b.harmonic_coherence) < 0.6 * b.coherence
    assert b.update_rate_hz is None and "alias ambiguous" in b.flags


def test_window_helpers() -> None:
    assert allowed_folds(0.9, 1.1) == [pytest.approx((0.0, 0.1))]
    assert allowed_folds(1.665, 2.035) == [pytest.approx((0.0, 0.335))]
    assert allowed_folds(0.2, 0.3) == [pytest.approx((0.2, 0.3))]
    assert alias_candidates(0.202, 1.665, 2.035) == [(2, -1)]
    assert sorted(alias_candidates(0.03, 0.9, 1.1)) == [(1, -1), (1, 1)]
    assert alias_candidates(0.45, 0.416, 0.509) == [(0, 1)]


def _z_scores(rng: np.random.Generator, n_records: int, near: bool) -> np.ndarray:
    """(estimate − true)/stated standard error of the torn-event beat on ``n_records`` random
    configurations of this file's generator (2¹⁶ frames each): far from synchronism (ODR 1600
    or 3200, 57 600–230 400 baud, beats 1–40 % of f_r) or near it (ODR 3200, 100–108 kbaud)."""
    z: list[float] = []
    while len(z) < n_records:
        odr = 3200 if near else int(rng.choice([1600, 3200]))
        baud = float(rng.uniform(100000, 108000) if near else rng.uniform(57600, 230400))
        s, f_r, _f_u, beat, _k = pair_stream(odr, baud, 1 << 16, seed=int(rng.integers(1 << 30)))
        if not near and not 0.01 <= beat / f_r <= 0.40:
            continue
        b = estimate_torn_beat(torn_indices(s), s.size, f_r, nominal_odr_hz=odr, samples=s)
        assert b.found and not b.ambiguous and b.beat_stderr_hz, b.reason
        z.append((b.beat_hz - beat) / b.beat_stderr_hz)
    return np.asarray(z)


@pytest.mark.slow
@pytest.mark.parametrize("near", [False, True], ids=["far", "near-synchronism"])
def test_beat_stderr_covers(near: bool) -> None:
    """``beat_stderr_hz`` (the report's beat uncertainty) is not optimistic: ± 1 s.e. covers
    the true beat in ≥ 68.3 % − 3 s.e. of 200 records and ± 2 s.e. in ≥ 95 % − 3 s.e.
    Measured here: far 78.0 % / 97.0 %, near 76.5 % / 98.0 % (± 2.9 / 1.2; other seeds
    82.5 / 97.0 and 79.0 / 98.0): somewhat conservative at 1 s.e., with rare outliers
    (largest |z| 4.6 and 3.8 here, 8.3 in 200 others)."""
    z = _z_scores(np.random.default_rng(11 if near else 10), 200, near)
    one, two = float(np.mean(np.abs(z) <= 1.0)), float(np.mean(np.abs(z) <= 2.0))
    assert one >= 0.683 - 3 * 0.033 and two >= 0.954 - 3 * 0.015, (one, two)
