"""The mismatch law's building blocks against closed forms derived independently of the
variogram machinery (benchctl.analysis.mismatch; docs/analysis/mismatch.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchctl.analysis.fit.model import term_basis
from benchctl.analysis.mismatch import (
    SensorNoise,
    density_ratio,
    expected_fit,
    fit_taus,
    frame_avar,
    frame_psd,
    mismatch_law,
    regime_of,
    sensor_avar,
    white_long_tau_ratio,
)
from benchctl.analysis.mismatch.response import point_weights
from benchctl.analysis.mismatch.variogram import frame_avar_terms

F_U = 3110.4  # ODR 3200 x 0.972
N = 205e-6  # g/√Hz (one-sided white 290 µg/√Hz)


@pytest.mark.parametrize("f_r", [864.86, 1729.73, 2500.0])
def test_skip_white_is_decimated_by_fu_over_fr_at_every_tau(f_r: float) -> None:
    """Reads slower than updates see distinct updates: i.i.d. frames of the sensor's variance
    N²·f_u, so AVAR(τ) = N²·(f_u/f_r)/τ at every τ and the density is √2·N·√(f_u/f_r)."""
    tau = 2.0 ** np.arange(0, 22) / f_r
    s = SensorNoise(N=N)
    assert frame_avar(s, tau, f_r, F_U) / sensor_avar(s, tau) == pytest.approx(F_U / f_r,
                                                                              rel=1e-9)
    band = (0.01 * f_r, 0.2 * f_r)
    assert density_ratio(s, band, f_r, F_U, nperseg=4096) == pytest.approx(
        math.sqrt(F_U / f_r), rel=1e-9)
    assert white_long_tau_ratio(f_r, F_U) == pytest.approx(math.sqrt(F_U / f_r))


def test_hold_short_tau_is_the_zero_order_hold_of_continuous_theory() -> None:
    """Many frames per update: the frame record is the continuous ZOH of the updates, whose
    AVAR (triangular autocovariance) is N²/τ·(1 − T_u/(2τ)) for τ ≥ T_u and 2N²τ/(3T_u²)·… below:
    2σ²τ/(3T_u) for τ ≤ T_u/2 (σ² = N²f_u)."""
    f_r = 200.0 * F_U
    t_u = 1.0 / F_U
    long = np.array([1.0, 2.0, 4.0, 16.0]) * t_u
    s = SensorNoise(N=N)
    got = frame_avar(s, long, f_r, F_U) / sensor_avar(s, long)
    assert got == pytest.approx(1.0 - t_u / (2.0 * long), rel=2e-3)
    short = np.array([0.1, 0.25, 0.5]) * t_u
    sigma2 = N * N * F_U
    assert frame_avar(s, short, f_r, F_U) == pytest.approx(2.0 * sigma2 * short / (3.0 * t_u),
                                                           rel=2e-2)


@pytest.mark.parametrize("r", [1.5, 2.224, 4.45, 5.929])
def test_hold_long_tau_unequal_hold_weights(r: float) -> None:
    """Updates held ⌊r⌋ or ⌈r⌉ frames: the frame mean over long τ weights them unequally,
    variance × E[w²]/E[w]² = 1 + φ(1 − φ)/r² (φ = frac(r)), counted by hand here."""
    f_r = r * F_U
    phi = r - math.floor(r)
    lo, hi = math.floor(r), math.floor(r) + 1
    w2 = (1 - phi) * lo**2 + phi * hi**2  # share 1 − φ of updates held ⌊r⌋ frames
    expected = w2 / r**2
    assert 1 + phi * (1 - phi) / r**2 == pytest.approx(expected)
    tau = np.array([4096.0, 65536.0]) / f_r
    s = SensorNoise(N=N)
    assert frame_avar(s, tau, f_r, F_U) / sensor_avar(s, tau) == pytest.approx(expected,
                                                                              rel=2e-3)
    assert white_long_tau_ratio(f_r, F_U) ** 2 == pytest.approx(expected)


def test_hold_psd_is_the_folded_sinc_squared() -> None:
    """S_f(f) = 2N²·Σ_k sinc²((f + k·f_r)/f_u), summed over 8001 images here."""
    f_r = 6907.9
    f = np.linspace(1.0, f_r / 2, 9)
    k = np.arange(-4000, 4001)
    images = np.sum(np.sinc((f[:, None] + k * f_r) / F_U) ** 2, axis=1)
    got = frame_psd(SensorNoise(N=N), f, f_r, F_U) / (2.0 * N * N)
    assert got == pytest.approx(images, abs=5e-5)


@pytest.mark.parametrize("f_r", [864.86, 3111.02, 6907.9])
def test_random_walk_keeps_k(f_r: float) -> None:
    """A random walk sampled at any instants is a random walk with the same K; the discrete
    record adds K²·T_r/(6m) (the sum over m frames of a walk: closed form)."""
    k = 5e-3
    m = 2.0 ** np.arange(0, 18)
    tau = m / f_r
    got = frame_avar(SensorNoise(K=k), tau, f_r, F_U)
    assert got == pytest.approx(k * k * tau / 3.0 + k * k / (6.0 * f_r * m), rel=1e-9)


def test_quantization_turns_white_when_decimated() -> None:
    """Q (white phase noise, y = f_u·Δe): with ≥ 2 updates between frames (f_u/f_r = 3.6) the
    differences share no e, frames are i.i.d. of variance 2Q²f_u²: AVAR = 2Q²f_u²/m."""
    q = 1e-6
    f_r = 864.86
    m = 2.0 ** np.arange(0, 12)
    got = frame_avar(SensorNoise(Q=q), m / f_r, f_r, F_U)
    assert got == pytest.approx(2 * q * q * F_U**2 / m, rel=1e-9)


@pytest.mark.parametrize("f_r", [864.86, 6907.9])
def test_flicker_floor_kept_at_long_tau(f_r: float) -> None:
    b = 1e-4
    tau = np.array([2.0**17, 2.0**19]) / f_r
    got = frame_avar(SensorNoise(B=b), tau, f_r, F_U)
    assert got == pytest.approx(2 * math.log(2) / math.pi * b * b, rel=0.01)


def test_repaired_duplicates_by_hand() -> None:
    """A share p of frames replaced by the previous one (skip: another update): the sum of m
    frames weights survivors 1, duplicated ones 2, torn ones 0 →
    AVAR(m) = σ²/m + p·σ²·(2m − 3)/m² (derived by hand from the second difference)."""
    f_r, p = 1729.73, 0.012
    sigma2 = N * N * F_U
    m = np.array([1.0, 2.0, 8.0, 64.0, 1024.0])
    got = frame_avar_terms(SensorNoise(N=N), m / f_r, f_r, F_U, dup_fraction=p)["N"]
    assert got == pytest.approx(sigma2 / m + p * sigma2 * (2 * m - 3) / m**2, rel=1e-9)


def test_expected_fit_returns_the_truth_on_the_model_curve() -> None:
    tau = fit_taus(200_000, 2000.0)
    s = SensorNoise(N=N, K=3e-3)
    parts = {"N": N * N * term_basis("N", tau), "K": 9e-6 * term_basis("K", tau)}
    w = point_weights(parts, np.round(tau * 2000.0).astype(np.int64), 200_000)
    got = expected_fit(tau, sensor_avar(s, tau), w, ["N", "K"])
    assert got["N"] == pytest.approx(N, rel=1e-6) and got["K"] == pytest.approx(3e-3, rel=1e-6)


def test_law_in_skip_and_near_synchronism() -> None:
    s = SensorNoise(N=N, K=5e-3)
    f_r = 1729.73
    law = mismatch_law(s, f_r, F_U, tau_s=fit_taus(51_892, f_r), n_frames=51_892,
                       band_hz=(17.3, 346.0), nperseg=4096)
    assert law.regime == "skip"
    assert law.k_ratio["N"] == pytest.approx(math.sqrt(F_U / f_r), rel=1e-4)
    assert law.k_ratio["K"] == pytest.approx(1.0, abs=1e-3)
    assert law.density_ratio == pytest.approx(math.sqrt(F_U / f_r), rel=1e-9)
    near = mismatch_law(s, 3111.02, F_U, tau_s=fit_taus(93_330, 3111.02), n_frames=93_330)
    assert near.regime == "near-synchronous"
    assert abs(near.k_ratio["N"] - 1.0) < 0.01  # the paper's Table 2 bauds: below 1 %
    assert regime_of(4610.15, 777.6) == "hold"


def test_law_in_hold_depends_on_the_tau_range() -> None:
    """Hold, f_r/f_u = 5.93: from τ ≥ 1 frame the fit sees the hold's low short-τ AVAR (N
    biased low); from τ ≥ 4 update periods (the pipeline's cut) much less."""
    f_r, f_u, n = 4610.15, 777.6, 138_304
    s = SensorNoise(N=N)
    every = mismatch_law(s, f_r, f_u, tau_s=fit_taus(n, f_r), n_frames=n)
    cut = mismatch_law(s, f_r, f_u, tau_s=fit_taus(n, f_r, tau_min_s=4 / f_u), n_frames=n)
    assert every.k_ratio["N"] < 0.8
    assert 0.95 < cut.k_ratio["N"] < 1.0
