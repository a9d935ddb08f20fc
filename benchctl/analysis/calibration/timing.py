"""Bench calibration fits (pure numpy): invert :func:`benchctl.bench.timing.frame_period_s`.

Input: frame periods measured from END counters (``FRAMES``, ``TICKS``, ``TICKHZ``) at known
settings, and the samples of one slow-ODR stream. Output: the profile parameters with standard
(1 σ) uncertainties. The model (achieved baud B, SPI clock f, pacing p, read mode m)::

    T = 3·β_p/B + max(0, S_m − [overlap]·β_p/B),   S_m = Σ_transactions (8·n/f + gap)

β_p = byte_bits + idle_bits(p) in bit times per byte. Timing identifies only β_p: byte_bits and
the idle bits are not separable (``byte_bits`` stays 10 for 8N1 and the idle bits are fitted).

* :func:`period_from_counters`: T from two streams of different length (difference of TICKS
  over difference of FRAMES), so constant start/end costs (reported as ``offset_ticks``) cancel.
* :func:`fit_line`: per pacing, T = a/B + b at a fast SPI clock (S hidden): a = bit times per
  frame, b = fixed time per frame not hidden (0 for the model with overlap).
* :func:`fit_timing`: weighted least squares of the whole model over all points for both
  overlap hypotheses (regimes hidden/exposed iterated), the better χ² wins when decisive.
* :func:`fit_clock_factor`: change-instant update-rate estimator
  (:mod:`benchctl.analysis.rate.update_rate`) at a
  slow ODR, frame rate from the END counters: odr_clock_factor = f_update / nominal ODR.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from benchctl.analysis._base import Result
from benchctl.analysis.rate.repeats import change_indices, repeat_stats_from_histogram
from benchctl.analysis.rate.update_rate import estimate_update_rate
from benchctl.bench import timing
from benchctl.bench.adxl346 import nominal_odr_hz
from benchctl.bench.config import McuProfile

#: Standard deviation of one stream's TICKS (ticks): both ends quantised to one tick.
TICK_SIGMA = 1.0 / math.sqrt(6.0)
#: Δχ² (after Birge scaling) by which the other overlap hypothesis must fit worse.
OVERLAP_DECISIVE = 25.0


@dataclass(frozen=True)
class PeriodPoint(Result):
    """One measured configuration. ``role``: ``line`` (fast SPI, bauds sweep), ``spi`` (slow
    SPI), ``check`` (held out: predicted, not fitted). ``baud`` achieved bit/s (usart clock /
    BRR), ``spi_hz`` achieved Hz, ``period_s`` ± ``stderr_s`` the MCU frame period, s."""

    role: str
    pacing: str
    read_mode: str
    baud: float
    spi_hz: float
    period_s: float
    stderr_s: float
    offset_ticks: float = 0.0

    def spi_bits_time_s(self) -> float:
        """SPI shift time of one sample read without CS gaps, s."""
        return sum(8 * n for n in timing.spi_transactions(self.read_mode)) / self.spi_hz  # type: ignore[arg-type]

    def transactions(self) -> int:
        """SPI transactions per sample read (pair 2, burst 1)."""
        return len(timing.spi_transactions(self.read_mode))  # type: ignore[arg-type]


def period_from_counters(
    short: tuple[int, int], long: tuple[int, int], tick_hz: float
) -> tuple[float, float, float]:
    """Frame period (s), its stderr (s) and the per-stream offset (ticks) from two streams'
    (FRAMES, TICKS): T = ΔTICKS / ΔFRAMES / TICKHZ; offset = TICKS_long − FRAMES_long·T."""
    (n1, t1), (n2, t2) = short, long
    if n2 <= n1:
        raise ValueError(f"long stream ({n2} frames) not longer than short one ({n1})")
    per_tick = (t2 - t1) / (n2 - n1)
    stderr = math.sqrt(2.0) * TICK_SIGMA / (n2 - n1) / tick_hz
    return per_tick / tick_hz, stderr, t2 - n2 * per_tick


@dataclass(frozen=True)
class LineFit(Result):
    """T = a/B + b for one pacing: ``bits_per_frame`` a (bit times) and ``fixed_s`` b (s),
    standard errors scaled by the Birge ratio when > 1; ``birge`` = √(χ²/dof)."""

    pacing: str
    n_points: int
    bits_per_frame: float
    bits_per_frame_stderr: float
    fixed_s: float
    fixed_stderr_s: float
    birge: float


def _wls(a: np.ndarray, y: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Weighted least squares with column scaling: (θ, covariance, χ²)."""
    aw = a / sigma[:, None]
    yw = y / sigma
    scale = np.linalg.norm(aw, axis=0)
    scale[scale == 0] = 1.0
    sol, *_ = np.linalg.lstsq(aw / scale, yw, rcond=None)
    theta = sol / scale
    cov = np.linalg.pinv((aw / scale).T @ (aw / scale)) / np.outer(scale, scale)
    chi2 = float(((aw @ theta - yw) ** 2).sum())
    return theta, cov, chi2


def _birge(chi2: float, dof: int) -> float:
    return math.sqrt(chi2 / dof) if dof > 0 else 1.0


def fit_line(points: Sequence[PeriodPoint]) -> LineFit:
    """Straight line T = a·(1/B) + b through one pacing's points (≥ 3 bauds)."""
    if len(points) < 3 or len({p.baud for p in points}) < 3:
        raise ValueError("a line fit needs at least 3 different bauds")
    x = np.array([1.0 / p.baud for p in points])
    a = np.column_stack([x, np.ones_like(x)])
    y = np.array([p.period_s for p in points])
    sig = np.array([p.stderr_s for p in points])
    theta, cov, chi2 = _wls(a, y, sig)
    birge = _birge(chi2, len(points) - 2)
    k = max(1.0, birge)
    return LineFit(points[0].pacing, len(points), float(theta[0]), k * math.sqrt(cov[0, 0]),
                   float(theta[1]), k * math.sqrt(cov[1, 1]), birge)


@dataclass(frozen=True)
class TimingFit(Result):
    """Whole-model fit. ``bits_per_byte``: pacing -> (β, stderr) bit times; ``gap_s`` /
    ``gap_stderr_s`` CS gap (None: no exposed point, not resolved); ``overlap`` the chosen
    hypothesis, ``overlap_resolved`` whether the other fits decisively worse; ``chi2`` per
    hypothesis ("overlap"/"no_overlap"), ``dof``; ``birge`` of the chosen fit (uncertainties
    are scaled by it when > 1); ``exposed`` per fitted point (S not hidden)."""

    bits_per_byte: dict[str, tuple[float, float]]
    gap_s: float | None
    gap_stderr_s: float | None
    overlap: bool
    overlap_resolved: bool
    chi2: dict[str, float]
    dof: int
    birge: float
    exposed: list[bool] = field(default_factory=list)

    def mcu(self, base: McuProfile) -> McuProfile:
        """``base`` with the fitted β (as idle bits over ``base.byte_bits``), gap, overlap."""
        upd: dict[str, object] = {"spi_overlaps_tx": self.overlap}
        for pacing, (beta, _) in self.bits_per_byte.items():
            upd[f"{pacing}_idle_bits"] = max(0.0, beta - base.byte_bits)
        if self.gap_s is not None:
            upd["spi_cs_gap_s"] = max(0.0, self.gap_s)
        return base.model_copy(update=upd)


def model_period_s(p: PeriodPoint, beta: float, gap: float, overlap: bool) -> float:
    """The model's frame period (s) for point ``p`` at β bit times per byte."""
    byte = beta / p.baud
    spi = p.spi_bits_time_s() + p.transactions() * gap
    return 3 * byte + max(0.0, spi - (byte if overlap else 0.0))


def _fit_hypothesis(
    pts: Sequence[PeriodPoint], overlap: bool, start: McuProfile
) -> tuple[dict[str, tuple[float, float]], float | None, float | None, float, list[bool], int]:
    """WLS of one overlap hypothesis, regimes iterated; the gap is constrained to ≥ 0 (a
    negative fit is refitted with the gap pinned at 0, keeping the unpinned stderr)."""
    pacings = sorted({p.pacing for p in pts})
    beta = {pc: timing.bits_per_byte(start, pc) for pc in pacings}  # type: ignore[arg-type]
    gap, gap_err, pinned = start.spi_cs_gap_s, 0.0, False
    exposed: list[bool] = []
    theta = cov = None
    for _ in range(20):
        new = [not overlap or p.spi_bits_time_s() + p.transactions() * gap > beta[p.pacing]
               / p.baud for p in pts]
        if new == exposed and theta is not None:
            break
        exposed = new
        free = any(exposed) and not pinned
        a = np.zeros((len(pts), len(pacings) + free))
        y = np.array([p.period_s for p in pts])
        for i, (p, e) in enumerate(zip(pts, exposed, strict=True)):
            a[i, pacings.index(p.pacing)] = (2.0 if (e and overlap) else 3.0) / p.baud
            if e:
                y[i] -= p.spi_bits_time_s() + (0.0 if free else p.transactions() * gap)
                if free:
                    a[i, -1] = p.transactions()
        theta, cov, _ = _wls(a, y, np.array([p.stderr_s for p in pts]))
        beta = {pc: float(theta[j]) for j, pc in enumerate(pacings)}
        if free:
            gap, gap_err = float(theta[-1]), math.sqrt(cov[-1, -1])
            if gap < 0:
                gap, pinned, exposed = 0.0, True, []
    assert theta is not None and cov is not None
    chi2 = float(sum(((p.period_s - model_period_s(p, beta[p.pacing], gap, overlap))
                      / p.stderr_s) ** 2 for p in pts))
    dof = len(pts) - len(theta)
    k = max(1.0, _birge(chi2, dof))
    betas = {pc: (beta[pc], k * math.sqrt(cov[j, j])) for j, pc in enumerate(pacings)}
    if any(exposed):
        return betas, gap, k * gap_err, chi2, exposed, dof
    return betas, None, None, chi2, exposed, dof


def fit_timing(
    points: Sequence[PeriodPoint], start: McuProfile, overlap: bool | None = None
) -> TimingFit:
    """Fit β per pacing, the CS gap and the overlap flag to the ``line``/``spi`` points.

    ``start`` seeds the regimes and supplies the old overlap flag when neither hypothesis
    fits decisively better; ``overlap`` forces a hypothesis.
    """
    pts = [p for p in points if p.role != "check"]
    if len(pts) < 3:
        raise ValueError("a timing fit needs at least 3 measured points")
    hyps = {True: _fit_hypothesis(pts, True, start), False: _fit_hypothesis(pts, False, start)}
    chi2 = {"overlap": hyps[True][3], "no_overlap": hyps[False][3]}
    if overlap is None:
        best = min(hyps, key=lambda h: hyps[h][3])
        dof = hyps[best][5]
        scale = max(1.0, hyps[best][3] / dof) if dof > 0 else 1.0
        resolved = (hyps[not best][3] - hyps[best][3]) / scale >= OVERLAP_DECISIVE
        chosen = best if resolved else start.spi_overlaps_tx
    else:
        chosen, resolved = overlap, True
    betas, gap, gap_err, c2, exposed, dof = hyps[chosen]
    return TimingFit(betas, gap, gap_err, chosen, resolved, chi2, dof, _birge(c2, dof), exposed)


def fit_spi_scale(
    points: Sequence[PeriodPoint], fit: TimingFit
) -> tuple[float, float, float, float] | None:
    """Diagnostic: the exposed ``spi`` points fitted with a free SPI time scale ε,
    T − (3 − [overlap])·β/B = ε·8n/f + k·gap, β fixed. Returns (ε, stderr, gap s, stderr s), or
    None with fewer than 3 such points or 2 SPI clocks. ε ≠ 1 means SPI time the model lacks
    that scales with the SPI clock (e.g. extra periodic reads)."""
    pts = [p for p, e in zip([q for q in points if q.role != "check"], fit.exposed, strict=True)
           if e and p.role == "spi" and p.pacing in fit.bits_per_byte]
    if len(pts) < 3 or len({p.spi_hz for p in pts}) < 2:
        return None
    ov = 2.0 if fit.overlap else 3.0
    y = np.array([p.period_s - ov * fit.bits_per_byte[p.pacing][0] / p.baud for p in pts])
    a = np.array([[p.spi_bits_time_s(), p.transactions()] for p in pts], dtype=float)
    sig = np.array([p.stderr_s for p in pts])
    theta, cov, chi2 = _wls(a, y, sig)
    k = max(1.0, _birge(chi2, len(pts) - 2))
    return (float(theta[0]), k * math.sqrt(cov[0, 0]), float(theta[1]),
            k * math.sqrt(cov[1, 1]))


def hidden_bytes(p: PeriodPoint, beta: float, gap: float) -> float | None:
    """SPI time hidden behind transmission at point ``p``, in byte times (β/B); None when the
    SPI read is fully hidden (only a lower bound), i.e. T = 3 bytes within 10⁻⁴."""
    byte = beta / p.baud
    extra = p.period_s - 3 * byte
    if extra <= 1e-4 * p.period_s:
        return None
    return (p.spi_bits_time_s() + p.transactions() * gap - extra) / byte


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
