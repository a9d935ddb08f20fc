"""Clock calibration (pure numpy): the sensor's clock factor and the host clock check.

* :func:`fit_clock_factor`: change-instant update-rate estimator
  (:mod:`benchctl.analysis.rate.update_rate`) at a slow ODR, frame rate from the END counters:
  odr_clock_factor = f_update / nominal ODR. Both rates are measured in MCU time (TICKS), so
  the factor is **relative to the MCU's clock** (its crystal): an MCU clock that runs fast by
  e makes the factor (1 + e) smaller than against true time.
* the host clock check: the same stream's frame rate by the host's clock
  (:func:`benchctl.bench.clock.host_frame_rate`, with a bound on its error) against the MCU's
  (:func:`benchctl.bench.clock.compare_clocks`), re-exported here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from benchctl.analysis._base import Result
from benchctl.analysis.rate.repeats import change_indices, repeat_stats_from_histogram
from benchctl.analysis.rate.update_rate import estimate_update_rate
from benchctl.bench.adxl346 import nominal_odr_hz
from benchctl.bench.clock import ClockComparison, HostRate, compare_clocks, host_frame_rate

__all__ = ["TICK_SIGMA", "ClockComparison", "ClockFit", "HostRate", "compare_clocks",
           "fit_clock_factor", "host_frame_rate"]

#: Standard deviation of one stream's TICKS (ticks): both ends quantised to one tick.
TICK_SIGMA = 1.0 / math.sqrt(6.0)


@dataclass(frozen=True)
class ClockFit(Result):
    """Sensor clock factor from one slow-ODR stream. ``resolved`` False: ``reason`` says why
    (too few frames per update or value changes, estimator not observable)."""

    resolved: bool
    reason: str
    nominal_odr_hz: float
    frame_rate_hz: float
    frames_per_update: float | None
    frames_per_update_stderr: float | None
    update_rate_hz: float | None
    update_rate_stderr_hz: float | None
    odr_clock_factor: float | None
    odr_clock_factor_stderr: float | None
    n_changes: int
    n_outliers: int
    coherence: float | None


def fit_clock_factor(
    samples: np.ndarray,
    frames: int,
    ticks: int,
    tick_hz: float,
    odr_hz: float,
    *,
    min_frames_per_update: float = 100.0,
    min_changes: int = 50,
) -> ClockFit:
    """odr_clock_factor = f_update / nominal ODR (``odr_hz`` Hz) from the samples (LSB) of a
    stream whose END counters were ``frames``, ``ticks`` at ``tick_hz``; f_frame = FRAMES ×
    TICKHZ / TICKS (its tick quantisation is added in quadrature)."""
    nominal = nominal_odr_hz(odr_hz)
    f_frame = frames * tick_hz / ticks
    rel_frame = TICK_SIGMA / ticks
    idx, _, (lengths, counts) = change_indices(np.asarray(samples))
    stats = repeat_stats_from_histogram(lengths, counts, int(np.asarray(samples).size))
    est = estimate_update_rate(idx, stats.mean_repeats, f_frame)

    def fail(reason: str) -> ClockFit:
        return ClockFit(False, reason, nominal, f_frame, est.period_frames,
                        est.period_stderr_frames, est.update_rate_hz, est.update_rate_stderr_hz,
                        None, None, int(idx.size), est.n_outliers, est.coherence)

    if not est.observable or est.period_frames is None or est.period_stderr_frames is None:
        return fail(f"update rate not observable: {est.reason}")
    if est.period_frames < min_frames_per_update:
        return fail(f"{est.period_frames:.1f} frames per update < {min_frames_per_update:g}: "
                    "repeats do not resolve the update grid (slower ODR or faster baud)")
    if idx.size < min_changes:
        return fail(f"{idx.size} value changes < {min_changes} (more updates or another axis)")
    rel = math.hypot(est.period_stderr_frames / est.period_frames, rel_frame)
    f_upd = f_frame / est.period_frames
    return ClockFit(True, "ok", nominal, f_frame, est.period_frames, est.period_stderr_frames,
                    f_upd, f_upd * rel, f_upd / nominal, f_upd / nominal * rel, int(idx.size),
                    est.n_outliers, est.coherence)
