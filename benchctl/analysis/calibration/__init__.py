"""benchctl.analysis.calibration

Bench calibration fits (pure): bit times per frame, SPI cost and the sensor clock factor.

Modules: timing (fits that invert the frame-period formula), clock (the sensor clock factor,
relative to the MCU's clock, and the host clock check), summary (measured against the old
profile, the profile fields to write, held-out checks).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from benchctl.analysis._lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(__name__, {
    "ClockComparison": ".clock",
    "ClockFit": ".clock",
    "HostRate": ".clock",
    "LineFit": ".timing",
    "PeriodPoint": ".timing",
    "TimingFit": ".timing",
    "compare_clocks": ".clock",
    "fit_clock_factor": ".clock",
    "host_frame_rate": ".clock",
    "fit_line": ".timing",
    "fit_spi_scale": ".timing",
    "fit_timing": ".timing",
    "period_from_counters": ".timing",
    "period_point": ".timing",
    "Calibration": ".summary",
    "summarise": ".summary",
})

if TYPE_CHECKING:  # static checkers and IDEs see the eager imports
    from benchctl.analysis.calibration.clock import (
        ClockComparison,
        ClockFit,
        HostRate,
        compare_clocks,
        fit_clock_factor,
        host_frame_rate,
    )
    from benchctl.analysis.calibration.summary import Calibration, summarise
    from benchctl.analysis.calibration.timing import (
        LineFit,
        PeriodPoint,
        TimingFit,
        fit_line,
        fit_spi_scale,
        fit_timing,
        period_from_counters,
        period_point,
    )

__all__ = [
    "Calibration",
    "ClockComparison",
    "ClockFit",
    "HostRate",
    "LineFit",
    "PeriodPoint",
    "TimingFit",
    "compare_clocks",
    "fit_clock_factor",
    "fit_line",
    "fit_spi_scale",
    "fit_timing",
    "host_frame_rate",
    "period_from_counters",
    "period_point",
    "summarise",
]
