"""Beat-comb detector (benchctl.analysis.comb.detect): families, resolution, null rate, isolated
lines.

Synthetic numpy data only. A tooth's *prominence* is set for an on-bin Hann line in the PSD the
detector uses: sine power A²/2 = 10^(dB/10) × floor × ENBW (ENBW = 1.5 fs/nperseg).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.signal import lfilter

from benchctl.analysis.comb.detect import detect_comb, psd_peak_interval
from benchctl.analysis.comb.lines import Comb, comb_spacing
from benchctl.analysis.comb.null import welch_dof
from benchctl.analysis.comb.psd import comb_nperseg, comb_psd
from benchctl.analysis.spectrum.welch import welch_psd
from tests.sources import CountingSource

FS = 3200.0  # Hz
N60 = 192_000  # 60 s at 3200 Hz
AUTO = comb_nperseg(N60, FS, None)  # the segment psd_peak_interval picks by default


def tones(
    n: int, freqs: np.ndarray, prom_db: float | np.ndarray, nperseg: int, seed: int,
    floor: float = 1.0, noise: np.ndarray | None = None,
) -> np.ndarray:
    """White noise of one-sided PSD ``floor`` (g²/Hz) plus sines ``prom_db`` above it."""
    rng = np.random.default_rng(seed)
    y = np.sqrt(floor * FS / 2.0) * rng.standard_normal(n) if noise is None else noise.copy()
    t = np.arange(n) / FS
    amp = np.sqrt(2.0 * 10.0 ** (np.broadcast_to(prom_db, np.shape(freqs)) / 10.0) * floor
                  * 1.5 * FS / nperseg)
    for f, a in zip(np.atleast_1d(freqs), np.atleast_1d(amp), strict=True):
        y += a * np.sin(2.0 * np.pi * f * t + rng.uniform(0.0, 2.0 * np.pi))
    return y


def comb_signal(spacing: float, ks: list[int] | range, prom_db: float = 10.0, seed: int = 0,
                n: int = N60, nperseg: int = AUTO) -> np.ndarray:
    return tones(n, spacing * np.asarray(list(ks), dtype=float), prom_db, nperseg, seed)


def test_comb_nperseg_resolution_and_segments() -> None:
    n = comb_nperseg(N60, FS, 5.0)
    assert FS / n <= 5.0 / 16  # 16 bins per spacing when the record allows it
    assert n < 2 * 16 * FS / 5.0
    n = comb_nperseg(N60, FS, 0.4)  # 16 bins would leave < 4 segments: the finest that keeps 4
    p = welch_psd(np.zeros(N60), FS, nperseg=n)
    assert p.n_segments >= 4 and 0.4 / p.resolution_hz >= 8
    assert comb_nperseg(N60, FS, None) == n
    assert comb_nperseg(10**8, FS, None) == 1 << 17  # capped: the PSD stays small
    assert comb_nperseg(1000, FS, 0.1) <= 1000


def test_welch_dof_hann_half_overlap() -> None:
    p = welch_psd(np.random.default_rng(0).standard_normal(1 << 16), FS, nperseg=1024)
    nu = welch_dof(p)
    assert nu == pytest.approx(2 * p.n_segments / (1 + 2 * 0.1667**2), rel=0.01)


FAMILIES = {
    "all": list(range(1, 11)),
    "odd-only": [1, 3, 5, 7, 9, 11, 13, 15],
    "even-only": [1, 2, 4, 6, 8, 10, 12, 14],  # fundamental plus even harmonics
    "missing fundamental": list(range(2, 11)),
    "every third missing": [1, 2, 4, 5, 7, 8, 10, 11],
}


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("spacing", [7.3, 41.7])
def test_families_give_the_true_fundamental(family: str, spacing: float) -> None:
    ks = FAMILIES[family]
    c = psd_peak_interval(comb_signal(spacing, ks, seed=len(family)), FS)
    assert c.found and c.method == "harmonic"
    assert c.spacing_hz == pytest.approx(spacing, rel=0.005)
    assert set(ks) <= set(c.teeth_k.tolist())
    assert c.p_value is not None and c.p_value <= 0.01
    assert c.spacing_stderr_hz is not None and abs(c.spacing_hz - spacing) < 5 * c.spacing_stderr_hz


def test_even_harmonics_alone_are_the_doubled_comb() -> None:
    """{2, 4, 6, …}·Δ is, by definition, the comb of spacing 2Δ (no power at odd multiples)."""
    c = psd_peak_interval(comb_signal(7.3, range(2, 20, 2)), FS)
    assert c.found and c.spacing_hz == pytest.approx(14.6, rel=0.005)
    assert c.teeth_k.tolist()[:9] == list(range(1, 10))


def test_no_subharmonic_without_power_half_way() -> None:
    c = psd_peak_interval(comb_signal(12.5, range(1, 13), prom_db=20.0), FS)
    assert c.spacing_hz == pytest.approx(12.5, rel=0.005)  # not 6.25 (Δ/2 explains them too)
    assert "fundamental ambiguous" not in c.flags


def test_fourteen_teeth_at_twenty_bins() -> None:
    nperseg = 16384
    spacing = 20 * FS / nperseg
    for prom in (10.0, 6.0):
        y = comb_signal(spacing, range(1, 15), prom, seed=14, nperseg=nperseg)
        c = detect_comb(welch_psd(y, FS, nperseg=nperseg))
        assert c.found, prom
        assert c.spacing_hz == pytest.approx(spacing, rel=0.005)
        assert c.bins_per_spacing == pytest.approx(20.0, rel=0.005)
    assert c.n_members >= 12 and c.teeth_k[0] == 1


def test_04hz_comb_in_a_60s_record() -> None:
    y = comb_signal(0.4, range(1, 11), 10.0, seed=4)
    for min_spacing in (None, 0.3):
        c = psd_peak_interval(y, FS, min_spacing_hz=min_spacing)
        assert c.found, min_spacing
        assert c.spacing_hz == pytest.approx(0.4, rel=0.005)
        assert c.resolution_hz is not None and 0.4 / c.resolution_hz >= 8  # resolution chosen
        assert c.psd_n_segments is not None and c.psd_n_segments >= 4
        assert c.n_members >= 9


@pytest.mark.parametrize(("spacing", "teeth"), [(1.0, 8), (5.0, 9), (30.0, 10), (100.0, 8)])
def test_comb_10db_above_white_floor(spacing: float, teeth: int) -> None:
    c = psd_peak_interval(comb_signal(spacing, range(1, teeth + 1), 10.0, seed=int(spacing)), FS)
    assert c.found
    assert c.spacing_hz == pytest.approx(spacing, rel=0.005)
    assert c.n_members == teeth
    np.testing.assert_allclose(c.teeth_freq_hz, spacing * c.teeth_k, atol=c.resolution_hz)
    assert np.all(c.teeth_prominence_db > 5.0) and np.median(c.teeth_prominence_db) > 7.0
    assert c.log10_p_value is not None and c.log10_p_value < -2
    json.dumps(c.to_dict())  # JSON-able


def test_coloured_floor_and_scaled_units() -> None:
    """A red floor 40 dB above the white part and a 1e-6 g scale: the comb still found."""
    rng = np.random.default_rng(5)
    noise = lfilter([1.0], [1.0, -0.995], rng.standard_normal(N60)) + rng.standard_normal(N60)
    y = tones(N60, 3.3 * np.arange(1, 11), 12.0, AUTO, 5, floor=100.0, noise=noise * 10.0)
    c = psd_peak_interval(y * 1e3, FS, scale=1e-6)  # samples in mg·1e-3 → g
    assert c.found and c.spacing_hz == pytest.approx(3.3, rel=0.005)


@pytest.mark.parametrize("freq", [0.9, 10.0, 123.4, 777.7])
def test_an_isolated_line_is_no_comb(freq: float) -> None:
    c = psd_peak_interval(tones(N60, np.array([freq]), 40.0, AUTO, 8), FS)
    assert not c.found and c.spacing_hz is None
    assert "not significant" in c.flags


def test_a_tone_with_its_second_harmonic_is_no_comb() -> None:
    y = tones(N60, np.array([61.0, 122.0, 501.3]), np.array([35.0, 25.0, 30.0]), AUTO, 9)
    c = psd_peak_interval(y, FS)
    assert not c.found


def test_three_teeth_are_too_few() -> None:
    c = psd_peak_interval(comb_signal(9.7, [1, 2, 3], prom_db=30.0), FS)
    assert not c.found
    assert "too few teeth" in c.flags


def test_short_or_empty_inputs() -> None:
    assert not psd_peak_interval(np.zeros(50_000), FS).found
    assert not psd_peak_interval(np.ones(100), FS).found
    c = detect_comb(welch_psd(np.random.default_rng(0).standard_normal(64), FS, nperseg=32))
    assert not c.found and c.flags == ("PSD too short",)


def test_chunked_source_and_bounded_work(monkeypatch: pytest.MonkeyPatch) -> None:
    """What the former wall-clock limits guarded, counted instead of timed (timings:
    docs/analysis/comb.md, benchmarks/): the record is read in chunks a bounded number of times
    (each chunk once, with one segment of overlap), and the search is one vectorised first
    stage plus a bounded number of candidate evaluations, whatever the PSD."""
    from benchctl.analysis.comb import detect, search

    class Reads(CountingSource):
        total = 0

        def __getitem__(self, key: slice) -> np.ndarray:
            out = super().__getitem__(key)
            self.total += out.size
            return out

    y = comb_signal(2.2, range(1, 30), 10.0, seed=2).astype(np.float32)
    src = Reads(y)
    c = psd_peak_interval(src, FS, chunk=50_000)
    assert c.found and c.spacing_hz == pytest.approx(2.2, rel=0.005)
    assert src.largest <= 50_000 + AUTO
    assert src.total <= 3 * y.size  # 1 + nperseg/chunk ≈ 2.6 passes here

    calls = {"first_stage": 0, "evaluate": 0, "sub_teeth": 0}

    def counted(name: str, fn: object) -> object:
        def wrapper(*args: object, **kwargs: object) -> object:
            calls[name] += 1
            return fn(*args, **kwargs)  # type: ignore[operator]
        return wrapper

    monkeypatch.setattr(detect, "first_stage", counted("first_stage", detect.first_stage))
    for name in ("evaluate", "sub_teeth"):
        monkeypatch.setattr(search.SearchContext, name,
                            counted(name, getattr(search.SearchContext, name)))
    max_candidates = 24
    c2 = detect_comb(comb_psd(y, FS), max_candidates=max_candidates)
    assert c2.found and c2.spacing_hz == pytest.approx(c.spacing_hz, rel=1e-9)
    assert calls["first_stage"] == 1
    # candidates (≤ 2·max_candidates evaluated) + one multiple tried per m = 6…2
    assert 1 <= calls["evaluate"] <= 2 * max_candidates + 5
    assert calls["sub_teeth"] <= 4  # one per sub-spacing m = 2…5


def test_old_pairwise_estimator_still_returns_a_comb() -> None:
    c = comb_spacing(2.0 + 7.3 * np.arange(1, 30), resolution_hz=0.05)
    assert isinstance(c, Comb) and c.found and c.method == "pairwise-lines"
    assert c.p_value is None and c.teeth_k.size == 0 and c.flags == ()


def _null_record(kind: str, seed: int) -> np.ndarray:
    rng = np.random.default_rng(10_000 + seed)
    x = rng.standard_normal(N60)
    if kind == "white":
        return x
    if kind == "red":
        return lfilter([1.0], [1.0, -0.95], x) + 0.3 * x
    if kind == "one-bit":  # 1-bit-quantised coloured noise
        return np.sign(lfilter([1.0], [1.0, -0.7], x) + 0.1)
    if kind == "lsb":  # integer LSB counts, ~1 LSB noise and a wandering offset
        return np.round(0.6 * x + 0.2 * lfilter([1.0], [1.0, -0.99], rng.standard_normal(N60)))
    # a few isolated unrelated lines (10–40 dB): one, or a tone with its 2nd harmonic + others
    n_lines = 1 + seed % 5
    f = rng.uniform(1.0, 1500.0, n_lines)
    if kind == "harmonic":
        f[0] = rng.uniform(1.0, 700.0)
        f = np.append(f, 2 * f[0])
    return tones(N60, f, rng.uniform(10.0, 40.0, f.size), AUTO, seed, noise=x * np.sqrt(FS / 2))


@pytest.mark.slow
def test_false_comb_rate_on_line_free_noise_and_isolated_lines() -> None:
    """≥ 200 records (60 s, 3200 Hz): no comb claimed in ≤ 5 % (measured: 0 of 204)."""
    kinds = ["white", "red", "one-bit", "lsb", "lines", "harmonic"]
    found = []
    for seed in range(204):
        kind = kinds[seed % len(kinds)]
        c = psd_peak_interval(_null_record(kind, seed), FS)
        if c.found:
            found.append((kind, seed, c.spacing_hz, c.teeth_k.tolist()))
    assert len(found) <= 0.05 * 204, found
    assert len(found) <= 2, found  # the measured rate is 0: a regression shows here first
