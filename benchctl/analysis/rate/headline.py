"""The run's headline update rate (Hz, with its standard error) and the check of the bench's
mean-repeats formula against it.

Headline, first that applies:

1. ``"change instants"``: the phase-connected fit of the instants the value changes
   (:func:`benchctl.analysis.rate.update_rate.estimate_update_rate`), when reads oversample;
2. ``"torn events"``: f_frame·(k ± beat/f_frame) from the torn-event beat, its sign resolved
   (:mod:`benchctl.analysis.beat`), also when reads are slower than updates;
3. none (None): the update rate is not measured (e.g. burst reads near synchronism).

The bench's formula payload bits/s ÷ (24 × repeats) is kept beside it, with the integer
repeat count (the paper's column) and with the cluster mean of the run lengths. The mean
is unbiased only while merges of equal consecutive updates do not depend on the run length;
a disturbance locked to the read phase (read-synchronous interference) or a signal makes
them depend on it. :func:`mean_repeats_note` says so when the mean-repeats rate differs from
the change-instant headline by more than :data:`MEAN_RATE_SIGMAS` standard errors of the
mean repeats (measured on the simulator: docs/analysis/rate.md).
"""

from __future__ import annotations

import math

from benchctl.analysis.rate.repeats import RepeatStats
from benchctl.analysis.rate.update_rate import UpdateRateEstimate

#: standard errors of the mean-repeats rate its difference from the headline may reach
#: before a note (its stated error is conservative: spread 0.73–0.84 of it on the simulator)
MEAN_RATE_SIGMAS = 2.0
#: how :func:`mean_repeats_note` begins (the report attaches that note to the mean-repeats rate)
MEAN_NOTE_PREFIX = "the bench's formula with the mean repeats"


def headline_update_rate(
    est: UpdateRateEstimate, torn_rate_hz: float | None, torn_rate_stderr_hz: float | None,
) -> tuple[float | None, float | None, str | None]:
    """(update rate Hz, its standard error Hz, source) of a run (module docstring): the
    change-instant fit ``est`` when observable, else the torn-event rate (sign resolved),
    else (None, None, None)."""
    if est.observable and est.update_rate_hz is not None:
        return est.update_rate_hz, est.update_rate_stderr_hz, "change instants"
    if torn_rate_hz is not None:
        return torn_rate_hz, torn_rate_stderr_hz, "torn events"
    return None, None, None


def mean_repeats_rate_stderr_hz(rate_hz: float | None, reps: RepeatStats) -> float | None:
    """Standard error (Hz) of the mean-repeats rate ``rate_hz`` = payload ÷ (24 × mean
    repeats): rate × s.e.(mean repeats) / mean repeats (the payload rate from the MCU
    counters is exact). None without a rate or a cluster of ≥ 2 runs."""
    se, mean = reps.mean_repeats_stderr, reps.mean_repeats
    if rate_hz is None or se is None or not mean:
        return None
    return rate_hz * se / mean


def mean_repeats_note(
    mean_hz: float | None, mean_stderr_hz: float | None, headline_hz: float | None,
    headline_stderr_hz: float | None, source: str | None,
) -> str | None:
    """One sentence when the mean-repeats rate ``mean_hz`` (± ``mean_stderr_hz``) differs from
    the change-instant headline by more than :data:`MEAN_RATE_SIGMAS` combined standard
    errors, else None (also without either, or with a torn-event headline: those runs do
    not oversample and have no mean-repeats rate)."""
    if (mean_hz is None or not mean_stderr_hz or headline_hz is None
            or source != "change instants"):
        return None
    se = math.hypot(mean_stderr_hz, headline_stderr_hz or 0.0)
    diff = mean_hz - headline_hz
    if abs(diff) <= MEAN_RATE_SIGMAS * se:
        return None
    return (f"{MEAN_NOTE_PREFIX} gives {mean_hz:.6g} Hz, "
            f"{100 * diff / headline_hz:+.2f} % ± {100 * se / headline_hz:.2f} % "
            f"({abs(diff) / se:.1f} standard errors) from the phase-connected update rate "
            f"{headline_hz:.7g} ± {headline_stderr_hz or 0.0:.2g} Hz: merges of equal "
            "consecutive updates depend on the run length here (e.g. read-synchronous "
            "interference), so the mean repeats are biased; the headline is the "
            "phase-connected rate")
