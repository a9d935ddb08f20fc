"""One run of campaigns/mismatch.yaml replayed on the simulator and referred to the sensor.

``sim.quick_stream`` (same firmware/sensor code as ``sim://``) → decode the 3-byte frames →
the analysis functions directly (not the report, not ``analyze_run``): torn reads found and
repaired (:class:`benchctl.analysis.beat.torn.RepairedSource`), the update rate measured from the
change instants when reads oversample, else from the torn-event beat, else the bench profile's
prediction (flagged, :data:`PROFILE_REL_SE`), then :func:`benchctl.analysis.analyze_samples`
with the pipeline's rules written out (density band (0.02, 0.4) × min(f_r, f_u)/2; the fit
starts at 4 update periods when reads oversample), and
:func:`benchctl.analysis.mismatch.refer_to_sensor` on its fit and density.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchctl import sim
from benchctl.analysis import AnalysisSettings, RecordingAnalysis, analyze_samples
from benchctl.analysis.beat.estimate import estimate_torn_beat
from benchctl.analysis.beat.torn import RepairedSource, torn_indices
from benchctl.analysis.mismatch import (
    Estimate,
    MismatchLaw,
    ReferredEstimates,
    SensorNoise,
    mismatch_law,
    refer_to_sensor,
)
from benchctl.analysis.rate.repeats import change_indices, repeat_stats_from_histogram
from benchctl.analysis.rate.update_rate import estimate_update_rate
from benchctl.bench import adxl346, timing
from benchctl.bench.config import BenchConfig
from benchctl.campaign.load import prepare
from benchctl.campaign.spec import RunSpec

REPO = Path(__file__).resolve().parents[1]
CAMPAIGN = REPO / "campaigns" / "mismatch.yaml"
#: relative standard error given to the profile's update rate when the run cannot measure it
#: (burst reads slower than updates): a calibrated clock factor known to 2 %.
PROFILE_REL_SE = 0.02


def campaign() -> tuple[BenchConfig, list[RunSpec], dict[str, object]]:
    """(bench, runs, analysis options) of campaigns/mismatch.yaml."""
    prep = prepare(CAMPAIGN)
    return prep.bench, prep.runs, dict(prep.loaded.campaign.analysis)


def sensor_truth(bench: BenchConfig, run: RunSpec, f_u: float) -> tuple[float, float, float]:
    """(configured N, N of the sensor's rounded output, configured K) in g/√Hz, g/√Hz, g/√s.
    The output adds the rounding, q²/12 per update (q = 1 LSB, 2 where the LSB is forced 0)."""
    noise = (bench.simulator or {})["sensor"]["noise"][run.axis]
    n_cfg = noise["white_ug_rthz"] * 1e-6 / math.sqrt(2.0)
    step = 2.0 if adxl346.lsb_forced_zero(run.odr_hz, run.range_g, run.full_res) else 1.0
    q_g = step / adxl346.lsb_per_g(run.range_g, run.full_res)
    n_out = math.sqrt(n_cfg**2 + q_g**2 / 12.0 / f_u)
    return n_cfg, n_out, noise.get("random_walk_ug_rts", 0.0) * 1e-6


@dataclass(frozen=True)
class Replay:
    """A replayed run: rates (Hz), the update rate used ± its standard error, the analysis, the
    torn fraction, the referral and the law evaluated at the simulator's truth."""

    run: RunSpec
    frame_rate_hz: float
    update_rate_true_hz: float
    update_rate_hz: float
    update_rate_stderr_hz: float
    update_rate_measured: bool
    n_cfg: float
    n_out: float
    k_cfg: float
    rec: RecordingAnalysis
    torn_fraction: float
    referred: ReferredEstimates
    law_at_truth: MismatchLaw


def _update_rate(s: np.ndarray, torn: np.ndarray, f_r: float, run: RunSpec,
                 bench: BenchConfig) -> tuple[float, float, bool, float | None]:
    """(f_u, its stderr, measured?, mean repeats) as the pipeline finds them."""
    changes, _, (lengths, counts) = change_indices(s, torn_idx=torn)
    reps = repeat_stats_from_histogram(lengths, counts, s.size)
    est = estimate_update_rate(changes, reps.mean_repeats, f_r)
    if est.observable and est.update_rate_hz and est.update_rate_stderr_hz:
        return est.update_rate_hz, est.update_rate_stderr_hz, True, reps.mean_repeats
    tb = estimate_torn_beat(torn, s.size, f_r, nominal_odr_hz=run.odr_hz, samples=s)
    if tb.update_rate_hz and tb.update_rate_stderr_hz:
        return tb.update_rate_hz, tb.update_rate_stderr_hz, True, reps.mean_repeats
    f_u = timing.update_rate_hz(run.odr_hz, bench.profile.sensor.odr_clock_factor)
    return f_u, PROFILE_REL_SE * f_u, False, reps.mean_repeats


def replay(bench: BenchConfig, run: RunSpec, analysis: dict[str, object],
           seed: int = 0) -> Replay:
    """Simulate ``run`` for its capture duration with ``seed`` and refer it (module doc)."""
    p = timing.predict(bench.profile, run.odr_hz, run.usart_baud, run.spi_hz, run.read_mode)
    assert run.capture.duration_s is not None
    n = int(run.capture.duration_s * p.frame_rate_hz)
    kw = dict(odr_hz=run.odr_hz, usart_baud=run.usart_baud, spi_hz=run.spi_hz, axis=run.axis,
              read_mode=run.read_mode, pacing=run.pacing, n_frames=n, seed=seed)
    raw = np.frombuffer(sim.quick_stream(bench, **kw), dtype=np.uint8).reshape(-1, 3)
    s = (raw[:, 1].astype(np.uint16) | (raw[:, 2].astype(np.uint16) << 8)).view(np.int16)
    truth = sim.quick_truth(bench, **kw)
    f_r = truth.frame_rate_hz
    torn = torn_indices(s)
    f_u, f_se, measured, reps = _update_rate(s, torn, f_r, run, bench)
    base = AnalysisSettings(**analysis)  # type: ignore[arg-type]
    lo, hi = base.density_band_fraction
    band = (lo * min(f_r, f_u) / 2.0, hi * min(f_r, f_u) / 2.0)
    tau_min = base.fit_min_updates / f_u if reps is not None and reps >= 2 else None
    settings = base.model_copy(update={"density_band_hz": band, "fit_min_tau_s": tau_min})
    src = RepairedSource(s, torn) if torn.size else s
    rec = analyze_samples(src, f_r, unit="LSB", lsb_per_g=256.0, settings=settings)
    fit = rec.fit
    assert fit is not None, rec.fit_error
    as_sampled = {name: Estimate(t.value, t.low, t.high) for name, t in fit.terms.items()
                  if t.supported and t.value is not None}
    as_sampled["density"] = Estimate(rec.noise_density_ug_rthz)
    used = ((rec.allan.tau_s >= fit.tau_min_s * (1 - 1e-12))
            & (rec.allan.tau_s <= fit.tau_max_s * (1 + 1e-12))
            & ~np.isin(rec.allan.tau_s, fit.excluded_tau_s))
    tau = rec.allan.tau_s[used]
    torn_fraction = torn.size / s.size
    latch = timing.pair_sampling_offset_s(run.spi_hz, bench.profile.mcu.spi_cs_gap_s)
    common = dict(tau_s=tau, n_frames=s.size, read_mode=run.read_mode,
                  torn_fraction=torn_fraction, latch_offset_s=latch, band_hz=band,
                  nperseg=rec.psd.nperseg, floor=fit.systematic_floor)
    referred = refer_to_sensor(
        as_sampled, frame_rate_hz=f_r, update_rate_hz=f_u, update_rate_stderr_hz=f_se,
        update_rate_measured=measured,
        lines_present=rec.comb.found or not fit.model_adequate, **common)  # type: ignore[arg-type]
    n_cfg, n_out, k_cfg = sensor_truth(bench, run, truth.update_rate_hz)
    fitted = [t for t in as_sampled if t != "density"]
    law = mismatch_law(SensorNoise(N=n_out, K=k_cfg), f_r, truth.update_rate_hz,
                       fitted_terms=fitted, **common)  # type: ignore[arg-type]
    return Replay(run, f_r, truth.update_rate_hz, f_u, f_se, measured, n_cfg, n_out, k_cfg, rec,
                  torn_fraction, referred, law)
