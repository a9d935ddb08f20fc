"""Welch PSD (blockwise = scipy), noise density, lines, comb spacing (synthetic + simulator)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.signal import welch

from benchctl.analysis.beat.torn import TornEventSource
from benchctl.analysis.comb.lines import comb_spacing, find_lines
from benchctl.analysis.spectrum.density import noise_density_ug_rthz
from benchctl.analysis.spectrum.welch import welch_psd
from benchctl.bench.config import BenchConfig
from benchctl.bench.timing import beat_hz, predict
from tests.sources import CountingSource

PAPER = Path(__file__).resolve().parents[1] / "configs" / "paper_bench.yaml"


def test_blockwise_welch_equals_scipy() -> None:
    y = np.random.default_rng(0).integers(-8, 8, 300_001).astype(np.int16)
    src = CountingSource(y)
    p = welch_psd(src, 3100.0, scale=1 / 256, nperseg=4096, overlap=0.5, chunk=20_000)
    g = y / 256.0
    f, ref = welch(g - g.mean(), fs=3100.0, window="hann", nperseg=4096, noverlap=2048,
                   detrend=False)
    np.testing.assert_allclose(p.freq_hz, f)
    np.testing.assert_allclose(p.psd_g2_hz, ref, rtol=1e-10)
    assert src.largest <= 20_000 + 4096  # never the whole record at once
    assert p.n_segments == (y.size - 2048) // 2048
    assert p.resolution_hz == pytest.approx(3100.0 / 4096)


def test_inputs_are_never_modified() -> None:
    y = np.random.default_rng(9).standard_normal((50_000, 2))[:, 1] - 1.0  # strided float view
    before = y.copy()
    welch_psd(y, 100.0, scale=2.0, nperseg=1024, chunk=5000)
    np.testing.assert_array_equal(y, before)


def test_noise_density_one_sided_asd() -> None:
    fs = 1000.0
    y = 290e-6 * np.sqrt(fs / 2) * np.random.default_rng(1).standard_normal(1 << 19)
    p = welch_psd(y, fs, nperseg=2048)
    assert noise_density_ug_rthz(p, (10.0, 400.0)) == pytest.approx(290.0, rel=0.02)
    np.testing.assert_allclose(p.asd_ug_rthz(), np.sqrt(p.psd_g2_hz) * 1e6)
    with pytest.raises(ValueError, match="no PSD bins"):
        noise_density_ug_rthz(p, (600.0, 700.0))


def test_lines_above_running_median() -> None:
    fs = 1000.0
    t = np.arange(1 << 18) / fs
    rng = np.random.default_rng(2)
    y = 1e-3 * rng.standard_normal(t.size) + 1e-3 * np.sin(2 * np.pi * 123.4 * t)
    y += 3e-4 * np.sin(2 * np.pi * 321.0 * t)
    p = welch_psd(y, fs, nperseg=8192)
    lines = find_lines(p, prominence_db=10.0)
    assert lines.freq_hz.size == 2
    np.testing.assert_allclose(lines.freq_hz, [123.4, 321.0], atol=p.resolution_hz / 3)
    assert np.all(lines.prominence_db >= 10.0)
    assert lines.prominence_db[0] > lines.prominence_db[1]


def test_comb_with_missing_members_spurious_lines_and_mirror() -> None:
    rng = np.random.default_rng(3)
    spacing = 7.3
    comb = 2.1 + spacing * np.arange(1, 60)
    comb = comb[rng.random(comb.size) > 0.3]  # 30 % of the teeth missing
    mirror = 400.0 - spacing * np.arange(1, 20) + 0.01 * rng.standard_normal(19)
    spurious = rng.uniform(0, 450, 12)
    f = np.concatenate([comb + 0.01 * rng.standard_normal(comb.size), mirror, spurious])
    c = comb_spacing(rng.permutation(f), resolution_hz=0.05)
    assert c.found
    assert c.spacing_hz == pytest.approx(spacing, rel=1e-3)
    assert c.spacing_stderr_hz is not None and c.spacing_stderr_hz < 0.01
    assert abs(c.spacing_hz - spacing) < 5 * c.spacing_stderr_hz
    assert c.n_members >= comb.size + mirror.size - 2
    assert not comb_spacing(np.array([10.0, 20.0]), 0.05).found


def test_no_comb_in_unrelated_lines() -> None:
    f = np.array([11.0, 37.3, 52.9, 101.7, 133.1, 210.4, 288.8])
    c = comb_spacing(f, resolution_hz=0.05)
    assert not c.found
    assert c.spacing_hz is None and c.n_lines == f.size
    r = comb_spacing(np.random.default_rng(4).uniform(0, 500, 40), 0.05)
    assert not r.found or r.n_members <= 20  # random lines never look like one comb


def _beat_run(baud: float, n: int):  # type: ignore[no-untyped-def]
    from benchctl import sim
    bench = BenchConfig(**yaml.safe_load(PAPER.read_text()))
    kw = dict(odr_hz=3200, usart_baud=baud, spi_hz=2.25e6, axis="y", n_frames=n, seed=7)
    raw = np.frombuffer(sim.quick_stream(bench, **kw), dtype=np.uint8).reshape(-1, 3)
    s = (raw[:, 1].astype(np.uint16) | (raw[:, 2].astype(np.uint16) << 8)).view(np.int16)
    return s, sim.quick_truth(bench, **kw), bench


BAUD_SWEEP = [102000, 102400, 102800, 103200, 103400, 103800, 104000, 104600, 105400, 106000]


@pytest.mark.slow
@pytest.mark.parametrize("baud", BAUD_SWEEP)
def test_comb_spacing_is_the_beat_on_simulator(baud: float) -> None:
    s, truth, bench = _beat_run(baud, 1 << 20)
    pred = predict(bench.profile, 3200, baud, 2.25e6, "pair")
    assert truth.beat_hz >= 1.0
    p = welch_psd(TornEventSource(s), truth.frame_rate_hz, nperseg=1 << 15)
    lines = find_lines(p, prominence_db=10.0)
    c = comb_spacing(lines.freq_hz, p.resolution_hz)
    assert c.found
    assert c.spacing_hz == pytest.approx(truth.beat_hz, rel=0.02)
    # the plan's prediction (same profile) and the simulated truth agree, and the measurement
    # sits next to both
    assert pred.beat_hz == pytest.approx(beat_hz(truth.frame_rate_hz, truth.update_rate_hz),
                                         rel=1e-3, abs=1e-3)
