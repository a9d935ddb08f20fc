"""refer_to_sensor and its helpers on exact inputs (the law's own expected fits, closed forms):
values, intervals, factor uncertainty and every note (benchctl.analysis.mismatch.refer)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchctl.analysis.mismatch import (
    Estimate,
    SensorNoise,
    fit_taus,
    frame_avar,
    mismatch_law,
    refer_to_sensor,
    update_autocorrelation,
)
from benchctl.analysis.mismatch.law import duplicate_fraction
from benchctl.analysis.mismatch.variogram import (
    empirical_variogram,
    frame_avar_from_variogram,
    update_variogram,
)

F_U = 3110.4
N = 205e-6
K = 5e-3


def _as_sampled(law_values: dict[str, float], rel: float = 0.01) -> dict[str, Estimate]:
    """Estimates at the law's expected values with a ±``rel`` interval in the squared value."""
    return {t: Estimate(v, v * math.sqrt(1 - rel), v * math.sqrt(1 + rel))
            for t, v in law_values.items()}


def _kw(f_r: float, n: int, tau_min: float | None = None) -> dict[str, object]:
    return dict(frame_rate_hz=f_r, n_frames=n, tau_s=fit_taus(n, f_r, tau_min_s=tau_min),
                read_mode="burst")


def test_skip_refers_back_exactly_with_the_update_rate_error() -> None:
    f_r, n, se = 1729.73, 103_784, 0.02 * F_U
    truth = SensorNoise(N=N, K=K)
    kw = _kw(f_r, n)
    law = mismatch_law(truth, f_r, F_U, tau_s=kw["tau_s"], n_frames=n)  # type: ignore[arg-type]
    ref = refer_to_sensor(_as_sampled(law.expected), update_rate_hz=F_U,
                          update_rate_stderr_hz=se, **kw)  # type: ignore[arg-type]
    rn = ref.values["N"]
    assert rn.value == pytest.approx(N, rel=1e-6)
    assert ref.values["K"].value == pytest.approx(K, rel=1e-4)
    c = math.sqrt(F_U / f_r)
    assert rn.factor == pytest.approx(c, rel=1e-4)  # the discrete walk adds K²T²/6 to N²
    assert rn.factor_stderr == pytest.approx(c * se / (2 * F_U), rel=0.01)  # dc/df_u = c/(2f_u)
    # interval: 1 % in N² from the fit and 2·(1 %) in N² from the factor, in quadrature
    sd = N * N * math.hypot(0.01, 2 * se / (2 * F_U))
    assert rn.low == pytest.approx(math.sqrt(N * N - sd), rel=1e-4)
    assert rn.high == pytest.approx(math.sqrt(N * N + sd), rel=1e-4)
    assert any(n.startswith("N: large mismatch correction") for n in ref.notes)
    assert any("white up to ODR/2" in n for n in ref.notes)


def test_hold_b_made_by_the_mismatch_comes_back_as_zero() -> None:
    """Hold, f_r/f_u 5.93, fit with N, B, K on a sensor without B: the law's expected B′ is
    the hold's short-τ deficit; the referral puts it back on N and says so."""
    f_r, f_u, n = 4610.15, 777.6, 276_609
    kw = _kw(f_r, n, tau_min=4 / f_u)
    law = mismatch_law(SensorNoise(N=N, K=K), f_r, f_u, tau_s=kw["tau_s"],  # type: ignore[arg-type]
                       n_frames=n, fitted_terms=["N", "B", "K"])
    assert law.expected["B"] > 2e-4  # a spurious B of ≥ 200 µg from the hold alone
    ref = refer_to_sensor(_as_sampled(law.expected), update_rate_hz=f_u,
                          update_rate_stderr_hz=0.0, **kw)  # type: ignore[arg-type]
    assert ref.values["B"].value == 0.0
    assert ref.values["N"].value == pytest.approx(N, rel=1e-3)
    assert ref.values["K"].value == pytest.approx(K, rel=1e-3)
    assert any(n.startswith("B: the as-sampled B is what the mismatch makes") for n in ref.notes)
    assert ref.regime == "hold"


def test_q_is_not_referable_when_decimated() -> None:
    f_r, n = 864.86, 51_892
    est = {"N": Estimate(4e-4, 3.9e-4, 4.1e-4), "Q": Estimate(1e-7, 0.5e-7, 1.5e-7)}
    ref = refer_to_sensor(est, update_rate_hz=F_U, update_rate_stderr_hz=0.0,
                          **_kw(f_r, n))  # type: ignore[arg-type]
    assert ref.values["Q"].value is None and ref.values["N"].value is not None
    assert any(n.startswith("Q not referable: in the skip regime") for n in ref.notes)


def test_unresolved_update_rate_refers_nothing() -> None:
    est = {"N": Estimate(3e-4, 2.9e-4, 3.1e-4), "density": Estimate(400.0)}
    ref = refer_to_sensor(est, update_rate_hz=None, update_rate_stderr_hz=None,
                          band_hz=(10.0, 300.0), **_kw(1729.73, 50_000))  # type: ignore[arg-type]
    assert all(v.value is None and v.factor is None for v in ref.values.values())
    assert ref.notes == ("update rate unresolved: the as-sampled noise terms cannot be referred "
                         "to the sensor (the mismatch factor needs f_u)",)


def test_raw_record_with_torn_spikes_is_not_referred() -> None:
    kw = _kw(1729.73, 50_000) | {"read_mode": "pair"}
    ref = refer_to_sensor({"N": Estimate(1e-3)}, update_rate_hz=F_U, update_rate_stderr_hz=1.0,
                          torn_fraction=0.01, torn_repaired=False, **kw)  # type: ignore[arg-type]
    assert ref.values["N"].value is None and "torn reads kept" in ref.notes[0]


def test_density_notes_and_near_synchronism() -> None:
    f_r, n = 3111.02, 186_661
    kw = _kw(f_r, n)
    est = {"N": Estimate(N, 0.99 * N, 1.01 * N), "density": Estimate(290.0, 285.0, 295.0)}
    ref = refer_to_sensor(est, update_rate_hz=F_U, update_rate_stderr_hz=0.02 * F_U,
                          band_hz=(31.1, 622.1), nperseg=4096, update_rate_measured=False,
                          lines_present=True, **kw)  # type: ignore[arg-type]
    dens = ref.values["density"]
    assert ref.regime == "near-synchronous"
    assert dens.value == pytest.approx(290.0, rel=0.01) and dens.factor_stderr is not None
    assert not any("large mismatch correction" in m for m in ref.notes)
    assert any("bench profile" in m for m in ref.notes)
    assert any("spectral lines" in m for m in ref.notes)


def test_supplied_update_correlation_changes_the_skip_law_exactly() -> None:
    """Updates with lag-1 correlation ρ₁ decimated 3.6× are i.i.d. frames of variance
    N²f_u/(1 + 2ρ₁): k′/k = √(3.6/(1 + 2ρ₁)); no white-assumption note then."""
    f_r, n, rho = 864.86, 51_892, (0.2,)
    kw = _kw(f_r, n)
    truth = SensorNoise(N=N, rho=rho)
    law = mismatch_law(truth, f_r, F_U, tau_s=kw["tau_s"], n_frames=n)  # type: ignore[arg-type]
    assert law.k_ratio["N"] == pytest.approx(math.sqrt(F_U / f_r / 1.4), rel=1e-6)
    ref = refer_to_sensor(_as_sampled(law.expected), update_rate_hz=F_U,
                          update_rate_stderr_hz=0.0, update_correlation=rho,
                          **kw)  # type: ignore[arg-type]
    assert ref.values["N"].value == pytest.approx(N, rel=1e-6)
    assert not any("white up to ODR/2" in m for m in ref.notes)


def test_update_autocorrelation_of_a_filtered_sensor() -> None:
    """MA(1) updates e_n + a·e_{n−1} (ρ₁ = a/(1 + a²) = 0.4 for a = 0.5) on a random walk."""
    rng = np.random.default_rng(7)
    e = rng.standard_normal(400_001)
    y = e[1:] + 0.5 * e[:-1] + np.cumsum(rng.standard_normal(400_000)) * 1e-3
    rho = update_autocorrelation(y, 4)
    assert rho[0] == pytest.approx(0.4, abs=0.01) and max(abs(r) for r in rho[1:]) < 0.01


def test_empirical_variogram_and_the_model_free_law() -> None:
    rng = np.random.default_rng(3)
    x = rng.standard_normal(5000)
    g = empirical_variogram(x, 20)
    direct = [0.5 * np.mean((x[j:] - x[:len(x) - j]) ** 2) if j else 0.0 for j in range(21)]
    assert g == pytest.approx(np.array(direct), rel=1e-9, abs=1e-12)
    # the analytic white variogram through the model-free path equals the law's frame AVAR
    lags = np.arange(40_000, dtype=float)
    gamma = update_variogram("N", N, lags, F_U)
    tau = np.array([1, 4, 16, 256, 4096]) / 1729.73
    assert frame_avar_from_variogram(gamma, tau, 1729.73, F_U) == pytest.approx(
        frame_avar(SensorNoise(N=N), tau, 1729.73, F_U), rel=1e-9)


def test_duplicates_of_the_repair() -> None:
    assert duplicate_fraction("burst", 0.01, 1729.73, F_U) == 0.0
    assert duplicate_fraction("pair", 0.01, 1729.73, F_U) == 0.01  # skip: every repair
    assert duplicate_fraction("pair", 0.01, 1729.73, 777.6, 8e-6) == 0.0  # hold proper
    near = duplicate_fraction("pair", 0.01, 3111.02, F_U, 8.11e-6)  # T_u − T_r = 0.06 µs
    assert near == pytest.approx(0.01 * (1 - (1 / F_U - 1 / 3111.02) / 8.11e-6))
    with pytest.raises(ValueError):
        duplicate_fraction("pair", 0.6, 1729.73, F_U)
