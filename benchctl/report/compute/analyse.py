"""Decoded samples -> RunReport: calls the analysis library and keeps what the report shows.

Runs in the worker processes of :mod:`benchctl.report.compute.batch`. All numbers come from
:mod:`benchctl.analysis` (pure functions); this module only chooses their inputs (the
re-decoded samples, the MCU frame rate, the bench profile's prediction) and reduces the
results to plot-sized arrays and named metrics (:mod:`benchctl.report.metrics`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from benchctl.acquire.runfile import RunData
from benchctl.analysis import analyze_run
from benchctl.bench import adxl346, timing
from benchctl.bench.config import BenchConfig
from benchctl.report.compute.curves import run_curves
from benchctl.report.compute.outcome import Outcome, from_run_analysis, settings_from
from benchctl.report.model import RunReport, Series, Uncertainty
from benchctl.report.reduce import reduce_mean_power

if TYPE_CHECKING:
    from benchctl.report.compute.decode import DecodedRun

#: PSD bins kept for plotting (the report.json has no PSD arrays; metrics are computed first).
PSD_PLOT_BINS = 4096
#: Samples shown in the time-series excerpt.
EXCERPT_SAMPLES = 2000


def predict_for(settings: dict[str, Any], bench: BenchConfig) -> timing.Prediction | None:
    """The bench profile's prediction for a run's settings (None when not computable)."""
    try:
        return timing.predict(bench.profile, float(settings["odr_hz"]),
                              float(settings["usart_baud"]), float(settings["spi_hz"]),
                              settings.get("read_mode", "pair"), settings.get("pacing", "tc"),
                              settings.get("frame_format", "paper"))
    except (KeyError, ValueError):
        return None


def analyse_run(base: RunReport, run: RunData, decoded: DecodedRun,
                settings: dict[str, Any]) -> RunReport:
    """Fill ``base`` with the metrics and plots of one complete run (decoded from raw)."""
    spec = run.spec
    lsb_per_g = adxl346.lsb_per_g(spec.range_g, spec.full_res)
    pred = predict_for(base.settings, run.bench)
    s = settings_from(settings)
    base.raw_check = decoded.check
    base.raw_matches = decoded.matches_stored
    base.analysis_settings = s.model_dump(mode="json")
    m = base.metrics
    m["frames"] = decoded.frames
    m["sync_losses"] = decoded.sync_losses
    m["discarded_bytes"] = decoded.discarded_bytes
    m["crc_errors"] = decoded.crc_errors  # None in the paper format (not detectable)
    m["lost_frames"] = decoded.lost_frames
    if pred is not None:
        m["predicted_update_rate"] = pred.update_rate_hz
        m["predicted_frame_rate"] = pred.frame_rate_hz
        m["predicted_beat"] = pred.beat_hz
    dev = run.device
    frames, ticks, tick_hz = dev.get("frames_sent"), dev.get("mcu_ticks"), dev.get("tick_hz")
    if not all(isinstance(v, int) and v > 0 for v in (frames, ticks, tick_hz)):
        base.error = "no MCU frame counters (END line) in the run file: no time base to analyse"
        return base
    if decoded.samples.size < 64:
        base.error = f"too little data to analyse ({decoded.samples.size} samples)"
        return base
    times = run.chunk_times_s
    offsets = run.chunk_end_offsets
    per_frame = timing.frame_bytes(spec.frame_format)
    host_frames = np.diff(np.concatenate(([0], offsets))) // per_frame if offsets.size else None
    try:
        ra = analyze_run(
            decoded.samples, lsb_per_g=lsb_per_g, frames=int(frames), ticks=int(ticks),
            tick_hz=float(tick_hz),
            host_chunk_times_s=times if times.size >= 2 else None,
            host_chunk_frames=host_frames if times.size >= 2 else None,
            beat_predicted_hz=None if pred is None else pred.beat_hz,
            update_rate_predicted_hz=None if pred is None else pred.update_rate_hz,
            nominal_odr_hz=adxl346.nominal_odr_hz(spec.odr_hz),
            settings=s, read_mode=spec.read_mode,
            pair_latch_offset_s=timing.pair_sampling_offset_s(
                float(spec.spi_hz), run.bench.profile.mcu.spi_cs_gap_s),
        )
    except ValueError as exc:
        base.error = f"analysis failed: {exc}"
        return base
    out = from_run_analysis(ra)
    fill_report(base, out)
    base.curves = run_curves(ra)  # full resolution: repaired and raw PSD/ADEV/fits, torn PSD
    m["duration"] = int(ticks) / float(tick_hz)
    if pred is not None:  # the profile's prediction, not the analysis' assumption
        m["predicted_update_rate"] = pred.update_rate_hz
    _rate_error(base, adxl346.nominal_odr_hz(spec.odr_hz))
    n = min(EXCERPT_SAMPLES, decoded.samples.size)
    torn = np.asarray(ra.torn.indices, dtype=np.int64)  # sorted sample indices
    base.excerpt_torn_s = [float(i) / ra.frame_rate_hz for i in torn[torn < n]]
    base.excerpt = Series(np.arange(n) / ra.frame_rate_hz,
                          decoded.samples[:n].astype(np.float64) / lsb_per_g)
    return base


#: update rates, best first, for update_rate_error
RATE_SOURCES = ("update_rate", "update_rate_beat", "update_rate_mean_repeats")


def _rate_error(run: RunReport, nominal_hz: float) -> None:
    """``update_rate_error`` (%) from the best update rate the run has, with its standard
    error in % of the nominal ODR."""
    name = next((n for n in RATE_SOURCES if run.metrics.get(n) is not None), None)
    rate = None if name is None else run.metrics[name]
    if name is None or rate is None:
        run.metrics["update_rate_error"] = None
        return
    run.metrics["update_rate_error"] = (float(rate) / nominal_hz - 1.0) * 100.0
    u = run.uncertainty.get(name)
    se = None if u is None else u.sigma()
    if se is not None:
        run.uncertainty["update_rate_error"] = Uncertainty("stderr", stderr=100.0 * se / nominal_hz)


def fill_report(report: RunReport, out: Outcome) -> None:
    """Copy an analysis outcome into the run's report (plot arrays reduced)."""
    report.metrics.update(out.metrics)
    report.uncertainty.update(out.uncertainty)
    report.caveats = {k: list(v) for k, v in out.caveats.items()}
    report.peaks_hz = list(out.peaks_hz)
    report.notes = list(out.notes)
    if out.psd_freq_hz is not None and out.asd_ug_rthz is not None:
        f, a = _reduce_psd(out.psd_freq_hz, out.asd_ug_rthz)
        report.psd = Series(f, a)
    if out.tau_s is not None and out.adev_ug is not None and out.tau_s.size:
        report.adev = Series(out.tau_s, out.adev_ug, out.adev_lo_ug, out.adev_hi_ug)
        report.adev_fits = dict(out.adev_fits_ug)
    report.fit_terms = list(out.fit_terms)
    report.filters = list(out.filters)


def _reduce_psd(f: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """At most ~PSD_PLOT_BINS linear bins, each its mean power (level preserved, see
    :mod:`benchctl.report.reduce`)."""
    return reduce_mean_power(f, a, PSD_PLOT_BINS)

