"""analyze_samples / analyze_run end to end: typed, JSON-able results; settings validation."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import yaml
from pydantic import ValidationError

import benchctl
from benchctl.analysis import AnalysisSettings, analyze_run, analyze_samples
from benchctl.bench.config import BenchConfig
from benchctl.bench.timing import predict
from benchctl.sim.noise import NoiseParams, generate

PAPER = Path(__file__).resolve().parents[1] / "configs" / "paper_bench.yaml"


def _shared() -> Path:
    env = os.environ.get("BENCHCTL_SHARED")
    return Path(env) if env else Path(benchctl.__file__).resolve().parents[1].parent / "shared"


def test_settings_defaults_and_validation() -> None:
    s = AnalysisSettings()
    assert s.nperseg == 16384 and s.overlap == 0.5 and s.tau_grid == "octave"
    assert s.tau_cap_fraction == 0.25 and s.fit_min_updates == 4.0
    assert AnalysisSettings.model_validate({"tau_grid": "dense", "tau_per_decade": 20})
    for bad in ({"overlap": 1.0}, {"tau_grid": "weekly"}, {"nperseg": 8}, {"bogus": 1},
                {"density_band_fraction": (0.5, 0.2)}, {"fit_terms": ["X"]}):
        with pytest.raises(ValidationError):
            AnalysisSettings.model_validate(bad)


def test_analyze_samples_g_and_lsb_agree() -> None:
    fs = 200.0
    y = generate(NoiseParams(white_ug_rthz=400.0, bias_instability_ug=30.0), 1 << 19, fs,
                 np.random.default_rng(1))
    lsb = np.round(y * 4096.0 + 0.3 * np.random.default_rng(2).standard_normal(y.size))
    s = AnalysisSettings(nperseg=4096, tau_grid="dense", tau_per_decade=6)
    a = analyze_samples(y, fs, settings=s)
    b = analyze_samples(lsb.astype(np.int32), fs, unit="LSB", lsb_per_g=4096.0, settings=s)
    assert a.noise_density_ug_rthz == pytest.approx(400.0, rel=0.05)
    assert b.noise_density_ug_rthz == pytest.approx(a.noise_density_ug_rthz, rel=0.05)
    assert a.fit is not None
    assert a.fit.white_density_one_sided_ug_rthz == pytest.approx(400, rel=0.05)
    assert a.density_band_hz == pytest.approx((2.0, 40.0))
    d = a.to_dict()
    text = json.dumps(d)  # plain JSON types only
    assert json.loads(text)["psd"]["nperseg"] == 4096
    assert d["allan"]["tau_s"][0] == pytest.approx(1 / fs)
    with pytest.raises(ValueError, match="lsb_per_g"):
        analyze_samples(lsb, fs, unit="LSB")
    with pytest.raises(ValueError, match="rate"):
        analyze_samples(y, 0.0)


def test_analyze_samples_on_real_mpu6050() -> None:
    path = _shared() / "realdata" / "mpu6050_sunsided" / "mpu6050_unmoved_10min.csv"
    if not path.exists():
        pytest.skip(f"real recording not available: {path}")
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    r = analyze_samples(data[:, 1], 99.32, settings=AnalysisSettings(
        nperseg=2048, density_band_hz=(2.0, 40.0), tau_grid="decade"))
    # SOURCE.md: one-sided ASD median over 2–40 Hz ≈ 0.42 mg/√Hz on x; ADEV(1.01 s) ≈ 0.31 mg
    assert r.noise_density_ug_rthz == pytest.approx(420.0, rel=0.05)
    k = int(np.argmin(np.abs(r.allan.tau_s - 1.01)))
    assert r.allan.adev_g[k] * 1e3 == pytest.approx(0.31, rel=0.1)


def _sim(odr: float, baud: float, n: int, seed: int = 5):  # type: ignore[no-untyped-def]
    from benchctl import sim
    bench = BenchConfig(**yaml.safe_load(PAPER.read_text()))
    kw = dict(odr_hz=odr, usart_baud=baud, spi_hz=2.25e6, axis="y", n_frames=n, seed=seed)
    raw = np.frombuffer(sim.quick_stream(bench, **kw), dtype=np.uint8).reshape(-1, 3)
    s = (raw[:, 1].astype(np.uint16) | (raw[:, 2].astype(np.uint16) << 8)).view(np.int16)
    return s, sim.quick_truth(bench, **kw), predict(bench.profile, odr, baud, 2.25e6, "pair")


def test_analyze_run_oversampled() -> None:
    s, truth, pred = _sim(25, 19200, 150_000)
    ticks = round(s.size / truth.frame_rate_hz * 1e6)
    t = np.arange(0, s.size, 1000) / truth.frame_rate_hz + 0.01
    r = analyze_run(
        s, lsb_per_g=256.0, frames=s.size, ticks=ticks, tick_hz=1e6,
        host_chunk_times_s=t, host_chunk_frames=[0] + [1000] * (t.size - 1),
        beat_predicted_hz=pred.beat_hz, update_rate_predicted_hz=pred.update_rate_hz,
    )
    assert r.frame_rate_hz == pytest.approx(truth.frame_rate_hz, rel=1e-5)
    assert r.frame_rate_host_hz == pytest.approx(truth.frame_rate_hz, rel=1e-3)
    assert r.repeats.repeat_count in (23, 24)
    assert r.update_rate.observable
    assert r.update_rate.update_rate_hz == pytest.approx(truth.update_rate_hz, rel=2e-3)
    assert r.effective_update_hz_mean == pytest.approx(truth.update_rate_hz, rel=5e-3)
    assert r.effective_update_hz_mean_host == pytest.approx(truth.update_rate_hz, rel=5e-3)
    assert r.torn.count == truth.torn_frames
    assert r.beat_source == "update-rate estimate"
    assert r.beat_hz == pytest.approx(truth.beat_hz, rel=1e-3)
    # 23.7 frames per update: k = 0, the beat |f_u - k f_r| is the update rate itself
    assert r.beat_alias_order == 0 and r.beat_regime == "oversampled"
    assert r.beat_hz == pytest.approx(truth.update_rate_hz, rel=1e-3) and r.beat_agrees
    assert r.recording.fit is not None
    assert r.recording.fit.tau_min_s >= 4.0 / truth.update_rate_hz * (1 - 1e-9)
    # the noise mixture behind the Allan intervals leaves the held samples out too (fitted to
    # them it was pure flicker), and says so
    av = r.recording.allan
    lo = av.composition_tau_min_s
    assert lo is not None and lo == pytest.approx(4.0 / r.update_rate.update_rate_hz, rel=1e-9)
    assert any(w.startswith(f"tau < {av.tau_s[av.tau_s >= lo * (1 - 1e-12)].min():g} s was left")
               for w in av.warnings)
    assert av.minimum is not None and av.minimum.tau_s >= lo * (1 - 1e-12)
    json.dumps(r.to_dict())


def test_analyze_run_near_unity_ratio_reports_beat() -> None:
    s, truth, pred = _sim(3200, 104000, 1 << 19)
    r = analyze_run(
        s, lsb_per_g=256.0, frames=s.size, ticks=round(s.size / truth.frame_rate_hz * 1e6),
        tick_hz=1e6, beat_predicted_hz=pred.beat_hz, update_rate_predicted_hz=pred.update_rate_hz,
        nominal_odr_hz=3200.0, settings=AnalysisSettings(nperseg=1 << 15),
    )
    assert not r.update_rate.observable and "beat" in r.update_rate.reason
    assert r.effective_update_hz_mode is None
    assert r.beat_source == "torn-events"
    assert r.beat_hz == pytest.approx(truth.beat_hz, rel=1e-5)  # was 2 % (torn-event comb)
    assert (r.beat_alias_order, r.beat_regime) == (1, "repeat") and r.beat_agrees
    assert r.update_rate_beat_hz == pytest.approx(truth.update_rate_hz, rel=1e-6)
    assert r.recording_raw is not None and r.recording_raw is not r.recording
    assert r.recording_raw.noise_density_ug_rthz > 2 * r.recording.noise_density_ug_rthz
    assert r.torn.count == pytest.approx(truth.torn_frames, rel=0.002)
    # torn reads repaired before PSD: the density is the sensor's (290 µg/√Hz + 2-LSB steps)
    assert r.recording.noise_density_ug_rthz == pytest.approx(296.0, rel=0.06)
