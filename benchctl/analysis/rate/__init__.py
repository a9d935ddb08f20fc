"""benchctl.analysis.rate

Rates: repeat counts, the effective and phase-connected update rate, timestamps (Hz).

Modules: repeats (runs of identical samples), update_rate (the change-instant estimator), headline
(the run's update rate and the mean-repeats check), timestamps (rate, jitter, gaps and drift
from per-sample timestamps).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from benchctl.analysis._lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(__name__, {
    "RepeatStats": ".repeats",
    "change_indices": ".repeats",
    "effective_update_rate_hz": ".repeats",
    "host_payload_bits_per_s": ".repeats",
    "mcu_payload_bits_per_s": ".repeats",
    "repeat_stats": ".repeats",
    "repeat_stats_from_histogram": ".repeats",
    "headline_update_rate": ".headline",
    "mean_repeats_note": ".headline",
    "mean_repeats_rate_stderr_hz": ".headline",
    "UpdateRateEstimate": ".update_rate",
    "estimate_update_rate": ".update_rate",
    "TimestampAnalysis": ".timestamps",
    "analyze_timestamps": ".timestamps",
})

if TYPE_CHECKING:  # static checkers and IDEs see the eager imports
    from benchctl.analysis.rate.headline import (
        headline_update_rate,
        mean_repeats_note,
        mean_repeats_rate_stderr_hz,
    )
    from benchctl.analysis.rate.repeats import (
        RepeatStats,
        change_indices,
        effective_update_rate_hz,
        host_payload_bits_per_s,
        mcu_payload_bits_per_s,
        repeat_stats,
        repeat_stats_from_histogram,
    )
    from benchctl.analysis.rate.timestamps import TimestampAnalysis, analyze_timestamps
    from benchctl.analysis.rate.update_rate import UpdateRateEstimate, estimate_update_rate

__all__ = [
    "RepeatStats",
    "TimestampAnalysis",
    "UpdateRateEstimate",
    "analyze_timestamps",
    "change_indices",
    "effective_update_rate_hz",
    "estimate_update_rate",
    "headline_update_rate",
    "host_payload_bits_per_s",
    "mcu_payload_bits_per_s",
    "mean_repeats_note",
    "mean_repeats_rate_stderr_hz",
    "repeat_stats",
    "repeat_stats_from_histogram",
]
