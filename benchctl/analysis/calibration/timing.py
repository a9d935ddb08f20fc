"""Bench timing fits (pure numpy): invert :func:`benchctl.bench.timing.frame_period_s`.

Input: frame periods measured from END counters (``FRAMES``, ``TICKS``, ``TICKHZ``) at known
settings. Output: the profile parameters with standard (1 σ) uncertainties. The model (achieved
baud B, SPI clock f, pacing p, read mode m, n = 3 bytes per frame; b = β_p/B one byte)::

    T = n·b + max(0, S − H) + X / N,   S = Σ_transactions (8·k/f + gap),   H = h_p·b·[overlap]
    X = max(0, S + C − H) − max(0, S − H),   C = 4·(16/f + gap)   (the periodic sensor check)

h_p = :func:`benchctl.bench.timing.tx_hidden_bytes` (1 under TC, 2 under B2B), N = the frames
per sensor check (:func:`benchctl.bench.timing.check_cycle_frames`). β_p = byte_bits +
idle_bits(p) in bit times per byte; timing identifies only β_p (``byte_bits`` stays 10 for 8N1
and the idle bits are fitted). Within one regime (S and S + C hidden or not, N fixed) T is
linear in β_p and the gap.

* :func:`period_point`: T from two streams of different length (difference of TICKS over
  difference of FRAMES), so constant start/end costs (reported as ``offset_ticks``) cancel; the
  uncertainty adds the sensor check's quantisation (each stream holds a whole number of checks).
* :func:`fit_line`: per pacing, T = a/B + b at a fast SPI clock (S hidden): a = bit times per
  frame, b = fixed time per frame not hidden (0 for the model with overlap).
* :func:`fit_timing`: weighted least squares of the whole model over all points for both
  overlap hypotheses (regimes iterated), the better χ² wins when decisive.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from benchctl.analysis._base import Result
from benchctl.analysis.calibration.clock import TICK_SIGMA
from benchctl.bench import timing
from benchctl.bench.config import McuProfile

#: Δχ² (after Birge scaling) by which the other overlap hypothesis must fit worse.
OVERLAP_DECISIVE = 25.0
#: Bytes of the frames calibrate streams (the paper format).
FRAME_BYTES = timing.FRAME_BYTES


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

    def check_bits_time_s(self) -> float:
        """SPI shift time of the sensor check without CS gaps, s."""
        return timing.sensor_check_time_s(self.spi_hz, 0.0)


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


def period_point(
    role: str, pacing: str, read_mode: str, baud: float, spi_hz: float,
    short: tuple[int, int], long: tuple[int, int], tick_hz: float, mcu: McuProfile,
) -> PeriodPoint:
    """A :class:`PeriodPoint` from two streams' (FRAMES, TICKS). Each stream holds a whole
    number of sensor checks, so ΔTICKS/ΔFRAMES differs from the mean period by up to one check
    cost X (as ``mcu`` predicts it) over ΔFRAMES: that quantisation (difference of two uniform
    phases, σ = X/√6/ΔFRAMES) is added to the tick quantisation."""
    t, err, off = period_from_counters(short, long, tick_hz)
    x = check_cost_s(mcu, baud, spi_hz, read_mode, pacing)
    err = math.hypot(err, x / math.sqrt(6.0) / (long[0] - short[0]))
    return PeriodPoint(role, pacing, read_mode, baud, spi_hz, t, err, off)


def check_cost_s(mcu: McuProfile, baud: float, spi_hz: float, read_mode: str,
                 pacing: str) -> float:
    """Time (s) the sensor check adds to its frame slot: X = max(0, S + C − H) − max(0, S − H)
    (0 when the profile models no check)."""
    if mcu.sensor_check_interval_s <= 0:
        return 0.0
    hidden = (timing.tx_hidden_bytes(pacing, mcu.spi_overlaps_tx)  # type: ignore[arg-type]
              * timing.bits_per_byte(mcu, pacing) / baud)  # type: ignore[arg-type]
    s = timing.spi_read_time_s(read_mode, spi_hz, mcu.spi_cs_gap_s)  # type: ignore[arg-type]
    c = timing.sensor_check_time_s(spi_hz, mcu.spi_cs_gap_s)
    return max(0.0, s + c - hidden) - max(0.0, s - hidden)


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
    are scaled by it when > 1); ``exposed`` per fitted point (S or S + C not hidden)."""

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


def _as_mcu(base: McuProfile, beta: float, gap: float, overlap: bool) -> McuProfile:
    """``base`` with β bit times per byte in either pacing, the gap and the overlap flag."""
    return base.model_copy(update={"byte_bits": beta, "tc_idle_bits": 0.0, "b2b_idle_bits": 0.0,
                                   "spi_cs_gap_s": gap, "spi_overlaps_tx": overlap})


def model_period_s(p: PeriodPoint, beta: float, gap: float, overlap: bool,
                   base: McuProfile | None = None) -> float:
    """The model's frame period (s) for point ``p`` at β bit times per byte: exactly
    :func:`benchctl.bench.timing.frame_period_s` (with ``base``'s sensor check interval)."""
    mcu = _as_mcu(base or McuProfile(), beta, gap, overlap)
    return timing.frame_period_s(mcu, p.baud, p.spi_hz, p.read_mode, p.pacing, FRAME_BYTES)  # type: ignore[arg-type]


def _weights(p: PeriodPoint, beta: float, gap: float, overlap: bool,
             interval: float) -> tuple[float, float, int]:
    """(w1, w2, h) of the point's regime: T = n·b + w1·(S − H) + w2·(S + C − H), H = h·b."""
    h = timing.tx_hidden_bytes(p.pacing, overlap)  # type: ignore[arg-type]
    b = beta / p.baud
    s = p.spi_bits_time_s() + p.transactions() * gap
    c = p.check_bits_time_s() + timing.SENSOR_CHECK_READS * gap
    e1 = s > h * b
    e2 = s + c > h * b
    if interval <= 0 or not e2:
        return float(e1), 0.0, h
    base = FRAME_BYTES * b + max(0.0, s - h * b)
    extra = max(0.0, s + c - h * b) - max(0.0, s - h * b)
    n = timing.check_cycle_frames(base, extra, interval)
    return float(e1) * (1.0 - 1.0 / n), 1.0 / n, h


def _rows(pts: Sequence[PeriodPoint], pacings: list[str], beta: dict[str, float], gap: float,
          overlap: bool, interval: float, free_gap: bool
          ) -> tuple[np.ndarray, np.ndarray, list[bool]]:
    """Design matrix and target of the regimes at (β, gap): columns β per pacing (+ gap)."""
    a = np.zeros((len(pts), len(pacings) + free_gap))
    y = np.array([p.period_s for p in pts])
    exposed = []
    for i, p in enumerate(pts):
        w1, w2, h = _weights(p, beta[p.pacing], gap, overlap, interval)
        exposed.append(w1 + w2 > 0)
        a[i, pacings.index(p.pacing)] = (FRAME_BYTES - h * (w1 + w2)) / p.baud
        k = p.transactions()
        y[i] -= w1 * p.spi_bits_time_s() + w2 * (p.spi_bits_time_s() + p.check_bits_time_s())
        gap_coef = w1 * k + w2 * (k + timing.SENSOR_CHECK_READS)
        if free_gap:
            a[i, -1] = gap_coef
        else:
            y[i] -= gap_coef * gap
    return a, y, exposed


def _fit_hypothesis(
    pts: Sequence[PeriodPoint], overlap: bool, start: McuProfile
) -> tuple[dict[str, tuple[float, float]], float | None, float | None, float, list[bool], int]:
    """WLS of one overlap hypothesis, regimes iterated; the gap is constrained to ≥ 0 (a
    negative fit is refitted with the gap pinned at 0, keeping the unpinned stderr)."""
    pacings = sorted({p.pacing for p in pts})
    beta = {pc: timing.bits_per_byte(start, pc) for pc in pacings}  # type: ignore[arg-type]
    gap, gap_err, pinned = start.spi_cs_gap_s, 0.0, False
    interval = start.sensor_check_interval_s
    sig = np.array([p.stderr_s for p in pts])
    exposed: list[bool] = []
    theta = cov = None
    for _ in range(30):
        a, y, new = _rows(pts, pacings, beta, gap, overlap, interval, False)
        free = not pinned and any(new)
        if free:
            a, y, new = _rows(pts, pacings, beta, gap, overlap, interval, True)
        theta, cov, _ = _wls(a, y, sig)
        old = (dict(beta), gap)
        beta = {pc: float(theta[j]) for j, pc in enumerate(pacings)}
        if free:
            gap, gap_err = float(theta[-1]), math.sqrt(cov[-1, -1])
            if gap < 0:
                gap, pinned = 0.0, True
        converged = new == exposed and all(
            abs(beta[pc] - old[0][pc]) <= 1e-12 * beta[pc] for pc in pacings
        ) and abs(gap - old[1]) <= 1e-15
        exposed = new
        if converged:
            break
    assert theta is not None and cov is not None
    chi2 = float(sum(((p.period_s - model_period_s(p, beta[p.pacing], gap, overlap, start))
                      / p.stderr_s) ** 2 for p in pts))
    dof = len(pts) - len(theta)
    k = max(1.0, _birge(chi2, dof))
    betas = {pc: (beta[pc], k * math.sqrt(cov[j, j])) for j, pc in enumerate(pacings)}
    if any(exposed):  # a pinned gap is 0 with the unpinned stderr
        return betas, gap, k * gap_err, chi2, exposed, dof
    return betas, None, None, chi2, exposed, dof


def fit_timing(
    points: Sequence[PeriodPoint], start: McuProfile, overlap: bool | None = None
) -> TimingFit:
    """Fit β per pacing, the CS gap and the overlap flag to the ``line``/``spi`` points.

    ``start`` seeds the regimes, supplies the sensor check interval (a firmware constant, not
    fitted) and the old overlap flag when neither hypothesis fits decisively better;
    ``overlap`` forces a hypothesis.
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
    points: Sequence[PeriodPoint], fit: TimingFit, start: McuProfile | None = None
) -> tuple[float, float, float, float] | None:
    """Diagnostic: the exposed ``spi`` points fitted with a free SPI time scale ε (β and the
    regimes fixed), T − (n − h·(w1 + w2))·β/B = ε·(SPI bit time of the exposed reads) +
    (CS gaps)·gap. Returns (ε, stderr, gap s, stderr s), or None with fewer than 3 such points
    or 2 SPI clocks. ε ≠ 1 means SPI time the model lacks that scales with the SPI clock."""
    pts = [p for p, e in zip([q for q in points if q.role != "check"], fit.exposed, strict=True)
           if e and p.role == "spi" and p.pacing in fit.bits_per_byte]
    if len(pts) < 3 or len({p.spi_hz for p in pts}) < 2 or fit.gap_s is None:
        return None
    interval = (start or McuProfile()).sensor_check_interval_s
    rows, ys = [], []
    for p in pts:
        beta = fit.bits_per_byte[p.pacing][0]
        w1, w2, h = _weights(p, beta, fit.gap_s, fit.overlap, interval)
        k = p.transactions()
        ys.append(p.period_s - (FRAME_BYTES - h * (w1 + w2)) * beta / p.baud)
        rows.append([w1 * p.spi_bits_time_s() + w2 * (p.spi_bits_time_s()
                                                        + p.check_bits_time_s()),
                     w1 * k + w2 * (k + timing.SENSOR_CHECK_READS)])
    sig = np.array([p.stderr_s for p in pts])
    theta, cov, chi2 = _wls(np.array(rows), np.array(ys), sig)
    k = max(1.0, _birge(chi2, len(pts) - 2))
    return (float(theta[0]), k * math.sqrt(cov[0, 0]), float(theta[1]),
            k * math.sqrt(cov[1, 1]))


def hidden_bytes(p: PeriodPoint, beta: float, gap: float,
                 interval: float = 0.0) -> float | None:
    """SPI time hidden behind transmission at point ``p``, in byte times (β/B); None when the
    SPI read is fully hidden (only a lower bound), i.e. T = 3 bytes + the check's share within
    10⁻⁴. The sensor check's share C/N (``interval`` > 0) is taken out first."""
    byte = beta / p.baud
    s = p.spi_bits_time_s() + p.transactions() * gap
    c = p.check_bits_time_s() + timing.SENSOR_CHECK_READS * gap
    extra = p.period_s - FRAME_BYTES * byte
    share = 0.0
    if interval > 0 and extra > 1e-4 * p.period_s:  # S exposed: the check costs all of C
        share = c / timing.check_cycle_frames(p.period_s, c, interval)
    if extra - share <= 1e-4 * p.period_s:
        return None
    return (s + share - extra) / byte
