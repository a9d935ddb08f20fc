"""Sample rate, jitter, gaps and drift from one timestamp per sample (pure numpy).

Input: timestamps in s, in sample order (``benchctl analyze FILE.csv --time-column``).

1. **Regular or bursty.** A first least-squares line ``t = a + P·i`` (i = sample index) gives
   the mean period P. When the median interval is below ``BURST_FRACTION`` × P the timestamps
   are *bursty*: host arrival times of buffered blocks (or a clock coarser than the period), not
   sample instants.
2. **Gaps.** An interval is a gap when it exceeds ``GAP_FACTOR`` × the reference period: the
   median interval (regular) or P (bursty). Regular timestamps: a gap of length Δt holds
   ``round(Δt / P) - 1`` missing samples (at least 1); the fit then uses *slot* indices (each
   gap advances the index by its missing samples), so dropped samples do not bias the rate, and
   P and the missing counts are refined once. Bursty timestamps: missing samples are not
   estimable (``missing_samples = None``; a late block is followed by a catching-up burst).
3. **Rate.** ``rate_hz = 1 / P``. Standard error: the least-squares slope error with the
   residual variance replaced by its long-run variance (overlapping batch means of ``lag`` + 1
   residuals, i.e. Newey–West with Bartlett weights; ``lag`` = the samples in ``HAC_WINDOW_S``,
   at least ``HAC_MIN_LAG``, at most N/20), so timestamp errors correlated over bursts do not
   make it optimistic. With independent errors it is the ordinary least-squares error.
4. **Jitter.** Residuals of the final line: rms and largest absolute value (s).
5. **Drift.** The first and second halves (by sample index) are fitted on their own; the rate
   drifts when their difference exceeds ``DRIFT_SIGMA`` combined standard errors (and 1e-9 of
   the rate, below float64 timestamp resolution).
6. **Order.** ``backwards``: intervals < 0 (non-monotonic timestamps); ``repeated``: intervals
   = 0. The fit uses the sample order either way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from benchctl.analysis._base import Result

#: fewest timestamps accepted (each half-record fit needs 4)
MIN_TIMESTAMPS = 8
#: an interval longer than this many reference periods is a gap
GAP_FACTOR = 1.5
#: median interval below this fraction of the fitted period: bursty timestamps
BURST_FRACTION = 0.5
#: half-record rates differing by more than this many standard errors: drift
DRIFT_SIGMA = 3.0
#: timestamp errors may be correlated over this long (s): Newey–West bandwidth
HAC_WINDOW_S = 1.0
#: smallest Newey–West bandwidth, samples
HAC_MIN_LAG = 16
#: gap positions kept in the result
MAX_GAPS_KEPT = 10_000


@dataclass(frozen=True)
class LineFit(Result):
    """Least-squares line ``t = offset_s + period_s × slot`` over ``n`` timestamps.

    ``rate_hz = 1 / period_s``; ``*_stderr_*`` standard errors (Newey–West, bandwidth ``lag``
    samples); ``offset_s`` relative to the first timestamp of the whole record."""

    n: int
    period_s: float
    period_stderr_s: float
    offset_s: float
    rate_hz: float
    rate_stderr_hz: float
    lag: int


@dataclass(frozen=True)
class TimestampAnalysis(Result):
    """Rate, jitter, gaps and drift of one timestamp series (module docstring).

    Times in s, rates in Hz. ``gap_after``: index of the sample before each gap (first
    ``MAX_GAPS_KEPT``). ``drift_hz`` = second-half rate − first-half rate ± ``drift_stderr_hz``;
    ``drift_ppm`` relative to ``fit.rate_hz``; ``drifting``: beyond ``DRIFT_SIGMA`` errors."""

    n_samples: int
    fit: LineFit
    first_half: LineFit
    second_half: LineFit
    median_interval_s: float
    bursty: bool
    jitter_rms_s: float
    jitter_max_s: float
    gap_threshold_s: float
    gap_count: int
    missing_samples: int | None
    longest_gap_s: float | None
    gap_after: np.ndarray
    backwards: int
    repeated: int
    drift_hz: float
    drift_stderr_hz: float
    drift_ppm: float
    drifting: bool


def _long_run_variance(r: np.ndarray, batch: int) -> float:
    """Long-run variance of a zero-mean series: overlapping batch means of ``batch`` samples
    (asymptotically the Newey–West estimator with Bartlett weights, bandwidth ``batch - 1``)."""
    n = r.size
    c = np.concatenate(([0.0], np.cumsum(r)))
    means = (c[batch:] - c[:-batch]) / batch
    dev = means - c[-1] / n
    return float(n * batch / ((n - batch + 1) * (n - batch)) * np.dot(dev, dev))


def _line(slots: np.ndarray, t: np.ndarray, stderr: bool = True) -> tuple[LineFit, np.ndarray]:
    """Fit ``t`` against ``slots``; the fit and its residuals (s). ``stderr=False``: skip the
    standard error (0)."""
    n = t.size
    x = slots.astype(np.float64)
    xc = x - x.mean()
    sxx = float(xc @ xc)
    tm = float(t.mean())
    period = float(xc @ (t - tm)) / sxx
    if not period > 0:
        raise ValueError("timestamps do not increase with the sample index "
                         f"(fitted period {period:g} s)")
    offset = tm - period * float(x.mean())
    r = t - (offset + period * x)
    lag = int(min(max(HAC_MIN_LAG, round(HAC_WINDOW_S / period)), max(1, n // 20)))
    se = 0.0
    if stderr:
        lrv = max(_long_run_variance(r, lag + 1), float(r @ r) / n / n)
        se = float(np.sqrt(lrv * n / (n - 2) / sxx))
    fit = LineFit(n=n, period_s=period, period_stderr_s=se, offset_s=offset,
                  rate_hz=1.0 / period, rate_stderr_hz=se / period**2, lag=lag)
    return fit, r


def _missing(dt: np.ndarray, gaps: np.ndarray, period: float) -> np.ndarray:
    """Missing samples in each gap interval (≥ 1), for a regular series of ``period`` s."""
    return np.maximum(1, np.rint(dt[gaps] / period).astype(np.int64) - 1)


def analyze_timestamps(times_s: np.ndarray) -> TimestampAnalysis:
    """Rate ± error, jitter, gaps, order and drift of per-sample timestamps (s, sample order).

    ValueError: fewer than ``MIN_TIMESTAMPS``, non-finite values, or no increase over the
    record."""
    t = np.asarray(times_s, dtype=np.float64)
    if t.ndim != 1 or t.size < MIN_TIMESTAMPS:
        raise ValueError(f"{t.size} timestamps (need >= {MIN_TIMESTAMPS})")
    if not np.all(np.isfinite(t)):
        raise ValueError("timestamps must be finite")
    t = t - t[0]
    n = t.size
    dt = np.diff(t)
    idx = np.arange(n, dtype=np.int64)
    fit0, _ = _line(idx, t, stderr=False)
    median = float(np.median(dt))
    bursty = not median >= BURST_FRACTION * fit0.period_s
    ref = fit0.period_s if bursty else median
    threshold = GAP_FACTOR * ref
    gaps = dt > threshold
    slots = idx
    missing: int | None = None
    if not bursty and gaps.any():
        period = median
        for _ in range(2):  # missing counts from the median, then from the fitted period
            k = np.zeros(dt.size, dtype=np.int64)
            k[gaps] = _missing(dt, gaps, period)
            slots = idx + np.concatenate(([0], np.cumsum(k)))
            period = _line(slots, t, stderr=False)[0].period_s
        missing = int(k.sum())
    elif not bursty:
        missing = 0
    fit, r = _line(slots, t)
    h = n // 2
    f1, _ = _line(slots[:h], t[:h])
    f2, _ = _line(slots[h:], t[h:])
    drift = f2.rate_hz - f1.rate_hz
    drift_se = float(np.hypot(f1.rate_stderr_hz, f2.rate_stderr_hz))
    drifting = abs(drift) > max(DRIFT_SIGMA * drift_se, 1e-9 * fit.rate_hz)
    where = np.flatnonzero(gaps)
    return TimestampAnalysis(
        n_samples=n, fit=fit, first_half=f1, second_half=f2, median_interval_s=median,
        bursty=bool(bursty), jitter_rms_s=float(np.sqrt(np.mean(r * r))),
        jitter_max_s=float(np.max(np.abs(r))), gap_threshold_s=float(threshold),
        gap_count=int(where.size), missing_samples=missing,
        longest_gap_s=float(dt[where].max()) if where.size else None,
        gap_after=where[:MAX_GAPS_KEPT].copy(), backwards=int(np.count_nonzero(dt < 0)),
        repeated=int(np.count_nonzero(dt == 0)), drift_hz=float(drift),
        drift_stderr_hz=drift_se, drift_ppm=float(drift / fit.rate_hz * 1e6),
        drifting=bool(drifting),
    )
