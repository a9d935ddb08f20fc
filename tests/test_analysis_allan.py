"""Overlapping Allan deviation: allantools parity, published ADIS16405 AVAR, grids, EDF/CI."""

from __future__ import annotations

import csv
import os
from pathlib import Path

import allantools
import numpy as np
import pytest

import benchctl
from benchctl.analysis._oadev_kernel import HAVE_NUMBA
from benchctl.analysis.allan import allan, edf_oavar, identify_alpha, phase_from_samples, tau_grid

BACKENDS = ["numpy", "numba"] if HAVE_NUMBA else ["numpy"]


def _shared() -> Path:
    env = os.environ.get("BENCHCTL_SHARED")
    return Path(env) if env else Path(benchctl.__file__).resolve().parents[1].parent / "shared"


ADIS = _shared() / "realdata" / "adis16405_smac"


@pytest.fixture(scope="module")
def adis_accel() -> np.ndarray:
    path = ADIS / "adis16405_imu1_accel_g.csv"
    if not path.exists():
        pytest.skip(f"real recording not available: {path}")
    return np.loadtxt(path, delimiter=",", skiprows=1)


@pytest.fixture(scope="module")
def noisy() -> np.ndarray:
    rng = np.random.default_rng(11)
    n = 300_000
    return -1.0 + 3e-3 * rng.standard_normal(n) + 1e-6 * np.cumsum(rng.standard_normal(n))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("grid", ["octave", "decade", "dense"])
def test_equals_allantools(noisy: np.ndarray, grid: str, backend: str) -> None:
    r = allan(noisy, 100.0, grid=grid, per_decade=12, backend=backend)  # type: ignore[arg-type]
    taus, ad, _, ns = allantools.oadev(noisy, rate=100.0, data_type="freq", taus=r.tau_s)
    np.testing.assert_allclose(taus, r.tau_s, rtol=1e-12)
    np.testing.assert_allclose(r.adev_g, ad, rtol=1e-9, atol=0)
    np.testing.assert_array_equal(r.n_terms, ns)


def test_integer_samples_with_scale_and_chunks() -> None:
    y = np.random.default_rng(2).integers(-5, 6, 200_001).astype(np.int16)
    r = allan(y, 3200.0, scale=1 / 256, grid="dense", chunk=4096)
    _, ad, _, _ = allantools.oadev(y / 256.0, rate=3200.0, data_type="freq", taus=r.tau_s)
    np.testing.assert_allclose(r.adev_g, ad, rtol=1e-9)


def test_phase_blocks_equal_one_cumsum() -> None:
    y = np.random.default_rng(0).standard_normal(10_007)
    x = phase_from_samples(y, 50.0, chunk=1000)
    ref = np.concatenate(([0.0], np.cumsum(y - y.mean()) / 50.0))
    np.testing.assert_allclose(x, ref, rtol=0, atol=1e-12)


def test_tau_grids() -> None:
    np.testing.assert_array_equal(tau_grid(100, "octave"), [1, 2, 4, 8, 16])
    np.testing.assert_array_equal(tau_grid(1000, "decade"), [1, 2, 4, 10, 20, 40, 100, 200])
    dense = tau_grid(1_000_000, "dense", per_decade=10)
    assert dense[0] == 1 and dense[-1] == 250_000 and np.all(np.diff(dense) > 0)
    assert 50 <= dense.size <= 55
    assert tau_grid(100, "octave", cap_fraction=0.5).max() == 32
    with pytest.raises(ValueError, match="unknown tau grid"):
        tau_grid(100, "weekly")  # type: ignore[arg-type]


def test_noise_identification() -> None:
    rng = np.random.default_rng(3)
    n = 1 << 16
    white = rng.standard_normal(n)
    cases = {
        0: white,
        -2: np.cumsum(white),
        2: np.diff(rng.standard_normal(n + 1)),
    }
    for alpha, y in cases.items():
        x = phase_from_samples(y, 1.0)
        assert identify_alpha(x, 4) == alpha
    assert identify_alpha(phase_from_samples(white[:100], 1.0), 8) is None


def test_edf_and_ci_coverage() -> None:
    # white FM, m = 1: [3(N-1)/2 - 2(N-2)/N] · 4/9 (SP 1065); CIs cover the truth ≈ 68 %
    n = 100_001
    assert edf_oavar(0, n, 1) == pytest.approx((3 * (n - 1) / 2 - 2 * (n - 2) / n) * 4 / 9)
    assert edf_oavar(-2, 1001, 250) >= 1.0
    rng = np.random.default_rng(7)
    sigma = 1e-3
    hits = 0
    total = 0
    for _ in range(20):
        y = sigma * rng.standard_normal(20_000)
        r = allan(y, 1.0, ms=np.array([1, 10, 100, 1000]))
        true = sigma / np.sqrt(r.tau_s)
        hits += int(np.sum((r.ci_low_g <= true) & (true <= r.ci_high_g)))
        total += true.size
    assert 0.55 <= hits / total <= 0.82  # nominal 68.3 %


def test_published_adis16405_avar(adis_accel: np.ndarray) -> None:
    pub = ADIS / "published_adis_av.csv"
    if not pub.exists():
        pytest.skip(f"published Allan variance not available: {pub}")
    rows = list(csv.DictReader(pub.open()))
    for col, channel in enumerate(("Accel_X", "Accel_Y", "Accel_Z")):
        sel = [r for r in rows if r["channel"] == channel]
        taus = np.array([float(r["tau_s"]) for r in sel])
        ref = np.array([float(r["allan_variance"]) for r in sel])
        r = allan(adis_accel[:, col], 100.0, ms=np.round(taus * 100.0).astype(np.int64))
        np.testing.assert_allclose(r.tau_s, taus, rtol=1e-12)
        np.testing.assert_allclose(r.avar_g2, ref, rtol=1e-5)


def test_adis16405_equals_allantools(adis_accel: np.ndarray) -> None:
    y = adis_accel[:, 0]
    r = allan(y, 100.0, grid="octave")
    _, ad, _, _ = allantools.oadev(y, rate=100.0, data_type="freq", taus=r.tau_s)
    np.testing.assert_allclose(r.adev_g, ad, rtol=1e-9)
