"""benchctl.analysis.calibration

Bench calibration fits (pure): bit times per frame, SPI cost and the sensor clock factor.

Modules: timing (fits that invert the frame-period formula), summary (measured against the old
profile, the profile fields to write, held-out checks).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from benchctl.analysis._lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(__name__, {
    "ClockFit": ".timing",
    "LineFit": ".timing",
    "PeriodPoint": ".timing",
    "TimingFit": ".timing",
    "fit_clock_factor": ".timing",
    "fit_line": ".timing",
    "fit_spi_scale": ".timing",
    "fit_timing": ".timing",
    "period_from_counters": ".timing",
    "Calibration": ".summary",
    "summarise": ".summary",
})

if TYPE_CHECKING:  # static checkers and IDEs see the eager imports
    from benchctl.analysis.calibration.summary import Calibration, summarise
    from benchctl.analysis.calibration.timing import (
        ClockFit,
        LineFit,
        PeriodPoint,
        TimingFit,
        fit_clock_factor,
        fit_line,
        fit_spi_scale,
        fit_timing,
        period_from_counters,
    )

__all__ = [
    "Calibration",
    "ClockFit",
    "LineFit",
    "PeriodPoint",
    "TimingFit",
    "fit_clock_factor",
    "fit_line",
    "fit_spi_scale",
    "fit_timing",
    "period_from_counters",
    "summarise",
]
