"""Noise density (benchctl.analysis.spectrum.density): unbiased at any segment count, its
68.3 % interval covers, lines are left out and named, an over-long segment is noted; on the
shared ADIS16405 recording it does not depend on nperseg beyond its interval.

The Monte-Carlo records come from this file's own generator (numpy normal deviates, never the
simulator or the code under test)."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import welch

from benchctl.analysis import AnalysisSettings, analyze_samples
from benchctl.analysis.spectrum.density import noise_density
from benchctl.analysis.spectrum.edf import band_mean_dof, welch_bin_dof
from benchctl.analysis.spectrum.tail import bin_survival
from benchctl.analysis.spectrum.welch import welch_psd

FS = 1000.0
D_UG = 300.0  # one-sided white density, µg/√Hz
BAND = (0.02 * FS / 2, 0.4 * FS / 2)  # the pipeline's default band at this rate


def _white(rng: np.random.Generator, n_records: int, n: int) -> np.ndarray:
    """White Gaussian records (g) of one-sided density D_UG: σ² = D²·fs/2."""
    return D_UG * 1e-6 * math.sqrt(FS / 2) * rng.standard_normal((n_records, n))


@pytest.mark.slow
def test_band_mean_dof_is_the_variance_of_welch_band_means() -> None:
    """ν of the band mean (segments, overlap, neighbouring-bin correlation) against the
    variance of scipy's Welch band means over 2000 records: the formula is within 3 standard
    errors of the empirical ν (relative s.e. √(2/1999) = 3.2 %) for 1, 3, 8 and 77 segments."""
    rng = np.random.default_rng(20)
    n = 10_000
    for nperseg in (256, 2048, 5000, 10_000):
        y = rng.standard_normal((2000, n))
        y -= y.mean(axis=1, keepdims=True)
        f, p = welch(y, fs=FS, window="hann", nperseg=nperseg, noverlap=nperseg // 2,
                     detrend=False, axis=-1)
        sel = (f >= BAND[0]) & (f <= BAND[1])
        m = p[:, sel].mean(axis=1) / (2.0 / FS)
        k = (n - nperseg // 2) // (nperseg - nperseg // 2)
        nu = band_mean_dof("hann", nperseg, nperseg // 2, k, sel.astype(float))
        emp = 2.0 / m.var()
        assert abs(emp / nu - 1.0) <= 3.0 * math.sqrt(2.0 / 1999), (nperseg, nu, emp)
    assert welch_bin_dof("hann", 4096, 2048, 1) == pytest.approx(2.0)
    assert welch_bin_dof("hann", 4096, 2048, 1000) / 1000 == pytest.approx(1.895, abs=1e-3)


def test_bin_tail_is_the_weighted_exponential_sum() -> None:
    """The saddlepoint tail of one Welch bin (3 overlapping segments) against 4·10⁶ draws of
    Σ λ_j E_j with the eigenvalues of the segments' correlation matrix: within 5 % at 10⁻³ and
    10⁻⁴ (the Gamma law of the same variance is 15–30 % light there); one segment is e^{−x}."""
    rng = np.random.default_rng(21)
    rho = 1.0 / 6.0  # Hann, 50 %: Σ w_t w_{t+N/2} / Σ w²
    lam = np.linalg.eigvalsh(np.eye(3) + rho * (np.eye(3, k=1) + np.eye(3, k=-1)))
    x = rng.exponential(size=(4_000_000, 3)) @ (lam / lam.sum())
    for q in (1e-3, 1e-4):
        xq = float(np.quantile(x, 1.0 - q))
        assert float(bin_survival(xq, "hann", 4096, 2048, 3)) == pytest.approx(q, rel=0.05)
    assert float(bin_survival(9.0, "hann", 4096, 2048, 1)) == pytest.approx(math.exp(-9.0),
                                                                             rel=0.03)


@pytest.mark.slow
def test_density_is_unbiased_and_its_interval_covers_at_any_segment_count() -> None:
    """300 white records of 20 000 samples per nperseg: 256, 2048, 8192 (155, 18, 3
    segments), 20 000 (one segment) and 65 536 (longer than the record: clipped to one
    segment). Bias of D̂² within 3 Monte-Carlo standard errors (≈ 0.1 %) of 0 in every case;
    coverage of the 68.3 % interval within 3 binomial s.e. (2.7 % each, 1.2 % pooled over the
    1500 records) of 68.3 %; lines claimed in ≤ 2 % of records (α = 1 %).
    main (median of the bins) gave −16.7 % at one segment and −3 % at three, with no interval."""
    rng = np.random.default_rng(22)
    n, n_rec = 20_000, 300
    hits_all = lines = 0
    for nperseg in (256, 2048, 8192, 20_000, 65_536):
        ratio, hits = [], 0
        for y in _white(rng, n_rec, n):
            nd = noise_density(welch_psd(y, FS, nperseg=nperseg), BAND)
            ratio.append((nd.value_ug_rthz / D_UG) ** 2)
            hits += nd.ci_ug_rthz[0] <= D_UG <= nd.ci_ug_rthz[1]
            lines += bool(nd.lines_hz)
        r = np.array(ratio)
        se = r.std(ddof=1) / math.sqrt(n_rec)
        assert abs(r.mean() - 1.0) <= 3.0 * se, (nperseg, r.mean(), se)
        assert abs(hits / n_rec - 0.683) <= 3.0 * math.sqrt(0.683 * 0.317 / n_rec), (
            nperseg, hits)
        hits_all += hits
    assert abs(hits_all / (5 * n_rec) - 0.683) <= 3.0 * math.sqrt(0.683 * 0.317 / (5 * n_rec))
    assert lines <= 0.02 * 5 * n_rec


def test_a_line_is_left_out_and_named_a_resonance_is_not() -> None:
    """White noise plus a 40 dB tone at 123.4 Hz and a resonance (noise band-passed, 6 bins
    wide, +6 dB): the tone's bins are left out and named in a note, the resonance's power
    stays (it is noise), and the density is the white level plus the resonance's share."""
    rng = np.random.default_rng(23)
    n = 1 << 17
    y = _white(rng, 1, n)[0]
    t = np.arange(n) / FS
    y += 0.02 * np.sin(2 * np.pi * 123.4 * t)
    spec = np.fft.rfft(_white(rng, 1, n)[0])
    f = np.fft.rfftfreq(n, 1 / FS)
    bump = (f > 150.0) & (f < 150.0 + 6 * FS / 4096)
    y += np.fft.irfft(spec * bump * math.sqrt(3.0), n)  # +3 in power: +6 dB over the bump
    psd = welch_psd(y, FS, nperseg=4096)
    nd = noise_density(psd, BAND)
    assert len(nd.lines_hz) == 1 and nd.lines_hz[0] == pytest.approx(123.4, abs=0.3)
    assert "left out of the noise density" in nd.notes[0] and "123.4" in nd.notes[0]
    share = 3.0 * bump.sum() / ((f >= BAND[0]) & (f <= BAND[1])).sum()
    expect = D_UG * math.sqrt(1.0 + share)
    lo, hi = nd.ci_ug_rthz
    assert lo <= expect * 1.003 and hi >= expect / 1.003, (nd.value_ug_rthz, expect)


def test_over_long_segment_is_clipped_with_a_note() -> None:
    """nperseg 65 536 on a 62 491-sample record (the issue's run length): one segment of the
    whole record, a note saying so, and a density within its interval of the 4096 and 16 384
    values (main: 298.9 / 291.6 / 249.4 µg/√Hz there, the last one −16.7 % and no warning)."""
    y = _white(np.random.default_rng(24), 1, 62_491)[0]
    vals = {}
    for nperseg in (4096, 16384, 65536):
        s = AnalysisSettings(nperseg=nperseg)
        rec = analyze_samples(y, FS, settings=s)
        assert rec.noise_density_ci_ug_rthz is not None and rec.noise_density_dof
        lo, hi = rec.noise_density_ci_ug_rthz
        assert lo < rec.noise_density_ug_rthz < hi
        vals[nperseg] = (rec.noise_density_ug_rthz, lo, hi)
        clipped = [n for n in rec.notes if n.startswith("nperseg")]
        assert bool(clipped) == (nperseg > y.size)
    assert "exceeds the record (62491 samples)" in next(
        n for n in analyze_samples(y, FS, settings=AnalysisSettings(nperseg=65536)).notes
        if n.startswith("nperseg"))
    for a in vals.values():
        for b in vals.values():
            assert abs(a[0] - b[0]) <= (a[2] - a[1]) / 2 + (b[2] - b[1]) / 2


def _adis() -> Path:
    env = os.environ.get("BENCHCTL_SHARED")
    shared = Path(env) if env else Path(__file__).resolve().parents[2] / "shared"
    return shared / "realdata" / "adis16405_smac" / "adis16405_imu1_accel_g.csv"


@pytest.mark.slow
def test_adis16405_density_does_not_depend_on_nperseg() -> None:
    """The real ADIS16405 recording (100 Hz, 10⁶ samples), band 1–20 Hz (the pipeline's
    default): at nperseg 4096, 16 384 and 65 536 each axis's density lies within the sum of
    the two intervals' half-widths of every other (measured: x 650.6 / 650.7 / 649.5,
    y 519.0 / 518.9 / 519.4, z 638.9 / 638.9 / 639.6 µg/√Hz, ±0.8); main's median moved by
    0.6 % (x 621.6 / 620.4 / 617.6), 5 half-widths of these intervals."""
    path = _adis()
    if not path.exists():
        pytest.skip(f"real recording not available: {path}")
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    for axis in range(3):
        got = []
        for nperseg in (4096, 16384, 65536):
            nd = noise_density(welch_psd(data[:, axis], 100.0, nperseg=nperseg), (1.0, 20.0))
            got.append((nd.value_ug_rthz, (nd.ci_ug_rthz[1] - nd.ci_ug_rthz[0]) / 2))
        for v_a, h_a in got:
            for v_b, h_b in got:
                assert abs(v_a - v_b) <= h_a + h_b, (axis, got)
