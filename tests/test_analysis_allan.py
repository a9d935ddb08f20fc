"""Overlapping Allan deviation: allantools parity, published ADIS16405 AVAR, grids, EDF/CI."""

from __future__ import annotations

import csv
import os
from pathlib import Path

import allantools
import numpy as np
import pytest

import benchctl
from benchctl.analysis.allan.core import phase_from_samples, tau_grid
from benchctl.analysis.allan.deviation import allan
from benchctl.analysis.allan.edf import edf_exact, edf_greenhall, edf_oavar
from benchctl.analysis.allan.kernel import HAVE_NUMBA
from benchctl.analysis.allan.noise_id import identify_alpha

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
    x = phase_from_samples(y, 50.0, chunk=1000)  # one pass: the first block's mean removed
    ref = np.concatenate(([0.0], np.cumsum(y - y[:1000].mean()) / 50.0))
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
    # white FM, m = 1: z_i = y_{i+1} - y_i has autocovariance (2, -1) so EDF = 2M²/(3M - 1),
    # M = N - 1 terms (SP 1065 Table 5's [3(N-1)/2 - 2(N-2)/N]·4/9 agrees to 3e-6 here)
    n = 100_001
    m_terms = n - 2
    assert edf_oavar(0, n, 1) == pytest.approx(2 * m_terms**2 / (3 * m_terms - 1), rel=1e-9)
    assert edf_oavar(0, n, 1) == pytest.approx((3 * (n - 1) / 2 - 2 * (n - 2) / n) * 4 / 9,
                                               rel=1e-5)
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


def test_greenhall_edf_equals_allantools() -> None:
    # Greenhall & Riley (2003) algorithm, overlapping AVAR (d = 2): allantools' implementation
    from allantools.ci import edf_greenhall as ref

    for alpha in (2, 1, 0, -1, -2):
        for n_phase in (101, 1001, 8193, 100_001):
            for m in (1, 2, 5, 16, 33, 34, 64, 250, 1000, 4096, 25_000):
                if n_phase - 2 * m < 1 or (alpha == 2 and (n_phase - 2 * m) / m <= 2):
                    continue  # allantools leaves white PM with M/m ≤ 2 unimplemented
                want = max(1.0, ref(alpha, 2, m, n_phase, overlapping=True))
                assert edf_greenhall(alpha, n_phase, m) == pytest.approx(want, rel=1e-10)


def test_exact_edf_agrees_with_greenhall_where_sampling_does_not_matter() -> None:
    # the exact sum for sampled data equals Greenhall's algorithm once m ≥ 64 (≤ 0.5 %), and
    # corrects it at m = 1 where the paper's τ0-prefiltered phase model differs (white FM:
    # 5461 exact = SP 1065 Table 5 vs 6411)
    n = 8192
    for alpha in (0, -1, -2):
        for m in (64, 256, 1024, 2048):
            assert edf_exact(alpha, n, m) == pytest.approx(edf_greenhall(alpha, n + 1, m),
                                                           rel=5e-3)
    assert edf_exact(0, n, 1) == pytest.approx(2 * (n - 1) ** 2 / (3 * (n - 1) - 1))
    assert edf_greenhall(0, n + 1, 1) > 1.15 * edf_exact(0, n, 1)


def test_spectral_line_is_not_classed_as_pm() -> None:
    # white noise + a strong line: the lag-1 test reads PM near τ ≈ period/2 …
    rng = np.random.default_rng(4)
    n = 1 << 17
    t = np.arange(n) / 100.0
    y = 1e-3 * rng.standard_normal(n) + 5e-3 * np.sin(2 * np.pi * 0.56 * t)
    x = phase_from_samples(y, 100.0)
    ms = tau_grid(n)
    raw = [identify_alpha(x, int(m)) for m in ms]
    assert any(a is not None and a >= 1 for a in raw)
    # … but the noise mixture behind the intervals gives the line's bump no white-PM share
    r = allan(y, 100.0)
    assert set(r.alpha.tolist()) <= {0, -1, -2}
    assert np.all(np.isfinite(r.edf)) and r.edf.max() < 2 * r.n_samples


def test_genuine_white_pm_is_accepted() -> None:
    # differenced white noise is white PM (AVAR ∝ τ⁻²): accepted, unless PM is disallowed
    y = np.diff(np.random.default_rng(5).standard_normal((1 << 16) + 1))
    r = allan(y, 1.0, ms=np.array([4, 16, 64]))
    assert np.all(r.alpha == 2)
    assert np.all(allan(y, 1.0, ms=np.array([4, 16, 64]), allow_pm=False).alpha == 0)


def test_identification_detrends() -> None:
    # a linear drift would read as random-walk FM at long τ; the detrended averages are white
    rng = np.random.default_rng(6)
    n = 1 << 16
    y = rng.standard_normal(n) + 1.5e-4 * np.arange(n)
    x = phase_from_samples(y, 1.0)
    assert identify_alpha(x, 256) == 0
    z = np.diff(x[::256])
    r1 = float(np.corrcoef(z[:-1], z[1:])[0, 1])
    assert r1 > 0.5  # without detrending the averages are strongly correlated


def test_flicker_fm_identification() -> None:
    # Kasdin–Walter flicker FM: after one difference the lag-1 α̂ of τ-averaged flicker is
    # -1.45, not -1 (Riley's FD rounding would call 45 % of them random walk)
    n = 1 << 14
    k = np.arange(1, n)
    h = np.concatenate(([1.0], np.cumprod((k - 0.5) / k)))
    rng = np.random.default_rng(8)
    found = []
    for _ in range(40):
        size = 1 << 15
        y = np.fft.irfft(np.fft.rfft(h, size) * np.fft.rfft(rng.standard_normal(n), size), size)
        x = phase_from_samples(y[:n], 1.0)
        found += [identify_alpha(x, m) for m in (4, 16, 64)]
    assert found.count(-1) / len(found) >= 0.85


def test_adev_minimum_and_its_edge_note() -> None:
    rng = np.random.default_rng(12)
    n = 1 << 15
    white = allan(rng.standard_normal(n), 1.0)  # still falling at the longest τ
    mn = white.minimum
    assert mn is not None and mn.at_edge and mn.note is not None and "still falling" in mn.note
    assert mn.tau_s == white.tau_s[-1] and mn.low_g <= mn.adev_g <= mn.high_g
    walk = allan(rng.standard_normal(n) + 0.01 * np.cumsum(rng.standard_normal(n)), 1.0)
    mn = walk.minimum
    assert mn is not None and not mn.at_edge and mn.note is None
    k = int(np.argmin(walk.adev_g))
    assert mn.adev_g == walk.adev_g[k] and mn.low_g <= walk.ci_low_g[k]
    assert mn.high_g >= walk.ci_high_g[k]  # the simultaneous upper limit is the wider one
    assert "minimum" in walk.to_dict() and walk.to_dict()["minimum"]["tau_s"] == mn.tau_s


def _exact_skew(c: np.ndarray, n_samples: int, m: int) -> float:
    """8 tr C³ / (2 tr C²)^1.5 from the full Toeplitz covariance C of the z_i."""
    from benchctl.analysis.allan.edf import KERNELS, d_lag

    nt = n_samples + 1 - 2 * m
    lags = np.arange(-(nt - 1), nt, dtype=float)
    col = sum(ci * d_lag(k, lags, m, m) for ci, k in zip(c, KERNELS, strict=True) if ci)
    idx = np.arange(nt)
    cm = col[(idx[:, None] - idx[None, :]) + nt - 1]
    return float(8 * np.sum((cm @ cm) * cm) / (2 * np.sum(cm * cm)) ** 1.5)


@pytest.mark.slow
def test_nystrom_skewness_of_mixtures() -> None:
    # the interval shape of a mixture: its Nyström skewness (node spacing ≤ m/4) within 1.6 %
    # of the full-matrix value (2049 second differences; measured ≤ 1.51 %, white FM, m = 32)
    from benchctl.analysis.allan.edf import mixture_moments

    for m in (32, 64):
        n = 2048 + 2 * m - 1
        for c in ([0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [0, 1, 0.5, 0.01], [0, 1, 0, 0.02]):
            cv = np.array(c, dtype=float)
            got = mixture_moments(cv, n, m)[2]
            assert got is not None
            assert got == pytest.approx(_exact_skew(cv, n, m), rel=0.016), (m, c)
    # nodes too coarse (spacing 8 > m/4): no Nyström shape, the chi-square one is used
    assert mixture_moments(np.array([0, 1.0, 0, 0]), 2048 + 31, 16)[2] is None


def test_held_samples_left_out_of_the_noise_mixture() -> None:
    # white updates at 100 Hz read 32× each at 3200 Hz: the held samples are no power law;
    # fitted to them the mixture is pure flicker (every label -1), left out it is white
    y = np.repeat(np.random.default_rng(5).standard_normal(4096), 32)
    whole = allan(y, 3200.0)
    assert np.all(whole.alpha == -1) and whole.warnings
    lo = 4 / 100.0
    cut = allan(y, 3200.0, composition_tau_min_s=lo)
    above = cut.tau_s >= lo
    assert np.all(cut.alpha[above][:-1] == 0)
    assert cut.composition["N"] > 10 * cut.composition["B"]
    assert cut.warnings == (f"tau < {lo:g} s was left out of the noise mixture behind the Allan "
                            "intervals; the intervals there assume the mixture extrapolated",)
