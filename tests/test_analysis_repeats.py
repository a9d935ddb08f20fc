"""Repeat counts, effective update rate, change-instant estimator and torn reads.

Synthetic sampled-and-held sequences plus the simulator's odr_sweep grid (paper bench).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from benchctl.analysis.beat.torn import RepairedSource, detect_torn, repair, torn_mask
from benchctl.analysis.rate.repeats import (
    change_indices,
    effective_update_rate_hz,
    host_payload_bits_per_s,
    mcu_payload_bits_per_s,
    repeat_stats,
    repeat_stats_from_histogram,
)
from benchctl.analysis.rate.update_rate import estimate_update_rate
from benchctl.bench.config import BenchConfig

PAPER = Path(__file__).resolve().parents[1] / "configs" / "paper_bench.yaml"


def held(n_frames: int, period_frames: float, sigma_lsb: float, seed: int, offset: float = 0.0,
         phase: float = 0.37) -> tuple[np.ndarray, np.ndarray]:
    """Frames reading a sensor that updates every ``period_frames`` frames (integer LSB noise).

    Returns (samples int16, update values)."""
    rng = np.random.default_rng(seed)
    k = np.floor(np.arange(n_frames) / period_frames + phase).astype(np.int64)
    updates = np.round(offset + sigma_lsb * rng.standard_normal(int(k[-1]) + 1))
    return updates[k].astype(np.int16), updates


def test_run_lengths_mode_and_cluster_mean() -> None:
    s = np.array([5, 5, 5, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 7, 7, 7, 7, 7, 7, 9], dtype=np.int16)
    st = repeat_stats(s)
    # complete runs: 3 (1s), 4 (2s), 3 (3s), 6 (7s); first and last runs excluded
    np.testing.assert_array_equal(st.lengths, [3, 4, 6])
    np.testing.assert_array_equal(st.counts, [2, 1, 1])
    assert st.repeat_count == 3
    assert st.mean_repeats == pytest.approx((3 + 3 + 4) / 3)
    assert st.cluster_fraction == pytest.approx(0.75)
    assert st.mean_run_length == pytest.approx(16 / 4)


@pytest.mark.parametrize("period", [71.18, 23.73, 5.93, 2.4])
def test_repeats_robust_to_merged_runs(period: float) -> None:
    s, upd = held(400_000, period, 0.8, seed=1)
    eq = np.mean(upd[1:] == upd[:-1])
    assert 0.3 <= eq <= 0.4  # 30–40 % of consecutive updates are equal
    st = repeat_stats(s)
    assert st.repeat_count in (int(np.floor(period)), int(np.ceil(period)))
    assert st.mean_repeats == pytest.approx(period, rel=0.01)
    assert st.mean_run_length > 1.3 * period  # the naive mean is biased by merges


def test_chunked_changes_equal_whole() -> None:
    s, _ = held(100_003, 5.93, 0.8, seed=2)
    a, na, ha = change_indices(s)
    b, nb, hb = change_indices(s, chunk=1000)
    np.testing.assert_array_equal(a, b)
    assert na == nb == a.size
    np.testing.assert_array_equal(ha[0], hb[0])
    np.testing.assert_array_equal(ha[1], hb[1])
    c, nc, _ = change_indices(s, chunk=1000, max_keep=10_000)
    assert nc == na and c.size < a.size and np.isin(c, a).all()


def test_payload_and_effective_rate_formulas() -> None:
    # the published ODR 25 @ 57600 example: ~42000 bit/s and 72 repeats -> 24.31 Hz
    assert effective_update_rate_hz(42000.0, 72) == pytest.approx(24.305, abs=0.01)
    assert mcu_payload_bits_per_s(frames=1750, ticks=1_000_000, tick_hz=1e6) == 42000.0
    assert host_payload_bits_per_s([0.0, 0.5, 1.0], [10, 875, 875]) == pytest.approx(42000.0)
    with pytest.raises(ValueError):
        mcu_payload_bits_per_s(1, 0, 1e6)
    with pytest.raises(ValueError):
        host_payload_bits_per_s([1.0], [5])


@pytest.mark.parametrize("period", [71.18, 23.73, 5.93, 2.7])
def test_update_rate_estimator_synthetic(period: float) -> None:
    s, _ = held(300_000, period, 0.8, seed=3)
    ch, _, (ln, cn) = change_indices(s)
    st = repeat_stats_from_histogram(ln, cn, s.size)
    est = estimate_update_rate(ch, st.mean_repeats, frame_rate_hz=1000.0)
    assert est.observable
    assert est.period_frames == pytest.approx(period, rel=2e-4)
    assert est.update_rate_hz == pytest.approx(1000.0 / period, rel=2e-4)
    assert est.period_stderr_frames is not None and est.period_stderr_frames < 1e-3 * period
    err = abs(est.period_frames - period)
    assert err < 6 * est.period_stderr_frames + 1e-9  # the stated uncertainty is honest


def test_update_rate_flags_undersampling() -> None:
    s, _ = held(50_000, 0.8, 3.0, seed=4)  # reads slower than updates
    ch, _, (ln, cn) = change_indices(s)
    st = repeat_stats_from_histogram(ln, cn, s.size)
    est = estimate_update_rate(ch, st.mean_repeats, 1000.0)
    assert not est.observable and est.update_rate_hz is None and "beat" in est.reason


def _torn_sequence(seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    clean = np.repeat(np.round(-0.5 + 0.8 * rng.standard_normal(20_000)), 6).astype(np.int64)
    torn = np.zeros(clean.size, dtype=bool)
    edges = np.flatnonzero(np.diff(clean) != 0) + 1
    pick = rng.choice(edges, 300, replace=False)
    out = clean.copy()
    for i in pick:  # low byte of the old value, high byte of the new one
        v = ((clean[i] & 0xFF00) | (clean[i - 1] & 0x00FF)) & 0xFFFF
        v = v - 0x10000 if v >= 0x8000 else v
        if abs(v - clean[i]) >= 128:
            out[i] = v
            torn[i] = True
    return out.astype(np.int16), torn


def test_torn_reads_synthetic() -> None:
    s, truth = _torn_sequence(5)
    assert truth.sum() > 50
    np.testing.assert_array_equal(torn_mask(s), truth)
    r = detect_torn(s, frame_rate_hz=600.0, chunk=777)
    assert r.count == truth.sum()
    assert r.per_frame == pytest.approx(truth.sum() / s.size)
    assert r.per_s == pytest.approx(truth.sum() / s.size * 600.0)
    np.testing.assert_array_equal(r.indices, np.flatnonzero(truth))
    fixed = repair(s, truth)
    assert not torn_mask(fixed).any()
    np.testing.assert_array_equal(RepairedSource(s)[100:5000], fixed[100:5000])


def _sim(odr: float, baud: float, n: int, seed: int = 1):  # type: ignore[no-untyped-def]
    from benchctl import sim
    bench = BenchConfig(**yaml.safe_load(PAPER.read_text()))
    kw = dict(odr_hz=odr, usart_baud=baud, spi_hz=2.25e6, axis="y", n_frames=n, seed=seed)
    raw = np.frombuffer(sim.quick_stream(bench, **kw), dtype=np.uint8).reshape(-1, 3)
    assert (raw[:, 0] == 0xCC).all()
    samples = (raw[:, 1].astype(np.uint16) | (raw[:, 2].astype(np.uint16) << 8)).view(np.int16)
    return samples, sim.quick_truth(bench, **kw)


@pytest.mark.parametrize(("odr", "baud"), [(25, 57600), (25, 19200), (100, 19200)])
def test_odr_sweep_on_simulator(odr: float, baud: float) -> None:
    s, truth = _sim(odr, baud, 200_000)
    ch, _, (ln, cn) = change_indices(s)
    st = repeat_stats_from_histogram(ln, cn, s.size)
    assert st.repeat_count in (int(np.floor(truth.repeats)), int(np.ceil(truth.repeats)))
    assert st.mean_repeats == pytest.approx(truth.repeats, rel=0.005)
    est = estimate_update_rate(ch, st.mean_repeats, truth.frame_rate_hz)
    assert est.update_rate_hz == pytest.approx(truth.update_rate_hz, rel=0.002)
    assert abs(est.update_rate_hz / truth.update_rate_hz - 1) < 1e-4  # what we actually see
    bits = 24 * truth.frame_rate_hz
    assert effective_update_rate_hz(bits, st.mean_repeats) == pytest.approx(
        truth.update_rate_hz, rel=0.005
    )
    torn = detect_torn(s, truth.frame_rate_hz)
    assert torn.count == truth.torn_frames


@pytest.mark.parametrize("baud", [102000, 104000, 106000])
def test_torn_count_matches_simulator_at_3200(baud: float) -> None:
    s, truth = _sim(3200, baud, 1 << 19, seed=2)
    r = detect_torn(s, truth.frame_rate_hz)
    assert truth.torn_frames > 1000
    assert abs(r.count - truth.torn_frames) <= 0.002 * truth.torn_frames


def _held_jittered(rng: np.random.Generator, n: int, period: float,
                   jitter: float) -> np.ndarray:
    """Frames 0…n−1 reading a sensor whose k-th update happens at frame (k + φ)·period + a
    white timing jitter (``jitter`` frames rms), 0.8 LSB noise (≈ 35 % equal consecutive
    updates): int16 samples."""
    m = int(n / period) + 3
    t_upd = np.sort((np.arange(m) + rng.uniform()) * period + jitter * rng.standard_normal(m))
    k = np.searchsorted(t_upd, np.arange(n), side="right")
    return np.round(0.8 * rng.standard_normal(m + 2))[k].astype(np.int16)


@pytest.mark.parametrize("jitter", [0.0, 0.05])
def test_update_rate_stderr_covers(jitter: float) -> None:
    """The change-instant standard error (the headline update rate's) over 300 records of
    10⁵ frames, periods uniform in 2.2–80 frames: ± 1 s.e. covers ≥ 68.3 % − 3 s.e., ± 2 s.e.
    ≥ 95.4 % − 3 s.e., and no record is off by more than 5 s.e. Before, periods near ratios of
    small integers (20.000, 48.999, 73.250, 34.0007 frames) were off by up to 20 s.e. (the
    rounding to frames is a slow sawtooth there) and P = 4.999 with 0.05 frame jitter lost its
    phase connection (66 % of the instants rejected, off by 106 s.e.). Measured (other
    seeds): jitter 0 → 85.3 % / 99.0 %, largest 2.9; 0.05 → 98.0 / 100 %; 0.1 → 100 / 100 %
    (the quantisation floor dominates: conservative); 0.3 → 61.5 / 93.0 %, largest 2.7
    (200 records)."""
    rng = np.random.default_rng(7 + int(100 * jitter))
    z = []
    for _ in range(300):
        period = float(rng.uniform(2.2, 80.0))
        s = _held_jittered(rng, 100_000, period, jitter)
        ch, _, (ln, cn) = change_indices(s)
        st = repeat_stats_from_histogram(ln, cn, s.size)
        est = estimate_update_rate(ch, st.mean_repeats, frame_rate_hz=1000.0)
        assert est.observable and est.period_frames and est.period_stderr_frames
        z.append((est.period_frames - period) / est.period_stderr_frames)
    za = np.abs(np.asarray(z))
    assert np.mean(za <= 1) >= 0.683 - 3 * 0.027 and np.mean(za <= 2) >= 0.954 - 3 * 0.012
    assert za.max() <= 5.0, za.max()
