"""benchctl.analysis.rate.timestamps: rate ± error, jitter, gaps, order, drift on synthetic data."""

from __future__ import annotations

import numpy as np
import pytest

from benchctl.analysis.rate.timestamps import MIN_TIMESTAMPS, analyze_timestamps

F = 99.7  # Hz
N = 60_000


def _white(seed: int, n: int = N, f: float = F, jitter_s: float = 2e-4) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return 5.0 + np.arange(n) / f + rng.normal(0.0, jitter_s, n)


def _bursty(seed: int, n: int = N, f: float = F, block: int = 8) -> np.ndarray:
    """Uniform sample instants delivered in blocks of ``block`` after a random latency (host
    arrival times): a stable rate, errors correlated over a block."""
    rng = np.random.default_rng(seed)
    b = np.arange(n) // block
    latency = rng.exponential(0.01, b[-1] + 1)[b]
    return (b * block + block - 1) / f + latency + (np.arange(n) % block) * 1e-5


def _correlated(seed: int, n: int = N, f: float = F) -> np.ndarray:
    """Uniform instants plus a latency wandering with 0.1 s correlation time (AR(1), 2 ms rms):
    the ordinary least-squares error is ≈ 4× too small here."""
    from scipy.signal import lfilter

    rng = np.random.default_rng(seed)
    rho = np.exp(-1.0 / (0.1 * f))
    latency = lfilter([np.sqrt(1 - rho**2)], [1.0, -rho], rng.normal(0.0, 2e-3, n))
    return np.arange(n) / f + latency


def test_white_jitter_rate_error_and_jitter() -> None:
    a = analyze_timestamps(_white(0))
    theory = 2e-4 * np.sqrt(12.0 / N**3) * F**2  # OLS slope error, in Hz
    assert a.fit.rate_stderr_hz == pytest.approx(theory, rel=0.15)
    assert abs(a.fit.rate_hz - F) < 4 * a.fit.rate_stderr_hz
    assert a.jitter_rms_s == pytest.approx(2e-4, rel=0.03)
    assert 3e-4 < a.jitter_max_s < 1.2e-3
    assert (a.bursty, a.gap_count, a.missing_samples, a.longest_gap_s) == (False, 0, 0, None)
    assert (a.backwards, a.repeated, a.drifting) == (0, 0, False)
    assert a.median_interval_s == pytest.approx(1 / F, rel=0.01)
    assert a.to_dict()["fit"]["lag"] == 100  # samples in 1 s


@pytest.mark.parametrize("kind", ["white", "bursty", "correlated"])
def test_stated_errors_are_calibrated(kind: str) -> None:
    """Over 40 records the rate error / stated error has unit spread (also with correlated
    timestamp errors, thanks to the Newey–West error), and drift false alarms are rare."""
    make = {"white": _white, "bursty": _bursty, "correlated": _correlated}[kind]
    runs = [analyze_timestamps(make(seed)) for seed in range(40)]
    z = np.array([(r.fit.rate_hz - F) / r.fit.rate_stderr_hz for r in runs])
    zd = np.array([r.drift_hz / r.drift_stderr_hz for r in runs])
    assert 0.7 < z.std() < 1.3 and 0.7 < zd.std() < 1.3
    assert sum(r.drifting for r in runs) <= 2
    assert all(r.bursty == (kind == "bursty") for r in runs)


def test_gaps_count_missing_samples_and_do_not_bias_the_rate() -> None:
    t = _white(1, jitter_s=1e-4)
    keep = np.ones(N, dtype=bool)
    keep[20_000:20_037] = False  # 37 samples dropped
    keep[41_000:41_005] = False  # 5 more
    a = analyze_timestamps(t[keep])
    assert a.gap_count == 2 and a.missing_samples == 42
    assert list(a.gap_after) == [19_999, 40_962]
    assert a.longest_gap_s == pytest.approx(38 / F, abs=1e-3)
    assert a.gap_threshold_s == pytest.approx(1.5 / F, rel=0.01)
    assert abs(a.fit.rate_hz - F) < 4 * a.fit.rate_stderr_hz  # slots, not indices
    assert not a.drifting
    assert a.jitter_max_s < 1e-3


def test_linear_rate_drift_is_detected() -> None:
    rng = np.random.default_rng(2)
    period = (1 / F) * (1 - 200e-6 * np.arange(N) / N)  # rate rises 200 ppm over the record
    t = np.concatenate(([0.0], np.cumsum(period[:-1]))) + rng.normal(0, 2e-4, N)
    a = analyze_timestamps(t)
    assert a.drifting
    assert a.drift_ppm == pytest.approx(100.0, rel=0.15)  # half-record means 1/4 and 3/4
    assert a.second_half.rate_hz > a.first_half.rate_hz


def test_bursty_arrival_times() -> None:
    a = analyze_timestamps(_bursty(3))
    assert a.bursty and a.missing_samples is None
    assert a.median_interval_s == pytest.approx(1e-5, rel=1e-3)
    assert a.gap_threshold_s == pytest.approx(1.5 / F, rel=0.01)  # fitted period, not median
    assert a.gap_count > 1000
    assert abs(a.fit.rate_hz - F) < 4 * a.fit.rate_stderr_hz


def test_coarse_clock_counts_repeated_and_backwards() -> None:
    t = np.floor(np.arange(4000) / 3200.0 * 1e3) / 1e3  # 3200 Hz stamped with a 1 ms clock
    t[100], t[101] = t[101] + 0.002, t[100]
    a = analyze_timestamps(t)
    assert a.bursty  # median interval 0 < period / 2
    assert a.repeated > 2500 and a.backwards == 1
    assert a.fit.rate_hz == pytest.approx(3200.0, rel=1e-3)


def test_exact_timestamps_are_not_drifting() -> None:
    a = analyze_timestamps(np.arange(1000) / 250.0)
    assert a.fit.rate_hz == pytest.approx(250.0, rel=1e-12)
    assert not a.drifting and a.jitter_max_s < 1e-12


@pytest.mark.parametrize(("t", "match"), [
    (np.arange(MIN_TIMESTAMPS - 1, dtype=float), "need >= 8"),
    (np.array([0, 1, 2, np.nan, 4, 5, 6, 7, 8.0]), "finite"),
    (-np.arange(20, dtype=float), "do not increase"),
    (np.zeros(20), "do not increase"),
])
def test_bad_timestamps_raise(t: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        analyze_timestamps(t)
