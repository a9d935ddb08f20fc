"""Precise sensor update-rate estimator from the instants at which the sample value changes.

A value can only change at a sensor update, so the change indices ``c_j`` (frame numbers, from
:func:`benchctl.analysis.rate.repeats.change_indices`) lie on the update grid
``c_j ≈ φ + k_j · P`` (P = frames per update, k_j integer update numbers, quantisation error
uniform in one frame). Updates whose value equals the previous one leave no change: k_j skips
integers, which the method tolerates (tested with 30–40 % equal consecutive updates).

Method:
1. P₀ = mean run length of the dominant single-update cluster (:mod:`repeats`).
2. Phase coherence: fold the first ≈256 updates' change indices (≥ 64 changes) at trial periods
   P₀·(1 ± 3 %) and take the period maximising the Rayleigh statistic |Σ exp(2πi c_j / P)| / n.
3. Phase-connected least squares: assign k_j = round((c_j - c_0)/P), fit c_j = φ + P k_j,
   reject |residual - median| > 1.25 frame (off the grid: torn fragments), refit; repeat on
   spans growing ×4 until the whole record is used. Standard error from the residual
   scatter, at least the RMS distance to the periods consistent with every change instant
   rounded to its frame (:func:`_feasible_rms`): near a ratio of small integers the rounding is a
   slow sawtooth, not independent errors, and the scatter alone understates the error up to
   20-fold.
4. ``update_rate_hz = frame_rate_hz / P``.

Only meaningful when reads oversample updates by ≥ 2 frames per update (typical run ≥ 2);
otherwise (P < 2, including reads slower than updates) the run is flagged ``observable=False``
and the update rate comes from the torn-event beat |f_update − k·f_read|, k = round(f_update /
f_read), instead (:mod:`benchctl.analysis.beat`: f_update = f_read·k ± beat, sign resolved).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from benchctl.analysis._base import Result

#: a change instant farther than this from the median residual is off the update grid (frames):
#: rounding to the frame spreads the residuals over one frame, so a run of residuals near one
#: end and the instant that slips to the other (a period near an integer) stay in
OFF_GRID_FRAMES = 1.25
#: largest timing allowance (frames) before the change instants are called inconsistent
#: with one grid (:func:`_feasible_width`)
MAX_JITTER_FRAMES = 1.0
JITTER_FACTOR = 1.0


@dataclass(frozen=True)
class UpdateRateEstimate(Result):
    """Result of the change-instant estimator.

    ``period_frames`` P (frames per update) ± ``period_stderr_frames``; ``update_rate_hz`` =
    frame rate / P ± ``update_rate_stderr_hz`` (Hz; ``None`` without a frame rate);
    ``coherence`` Rayleigh statistic (0…1) at P; ``n_changes`` used, ``n_outliers`` rejected.
    """

    observable: bool
    reason: str
    period_frames: float | None
    period_stderr_frames: float | None
    update_rate_hz: float | None
    update_rate_stderr_hz: float | None
    coherence: float | None
    n_changes: int
    n_outliers: int


def _rayleigh(c: np.ndarray, periods: np.ndarray) -> np.ndarray:
    """|mean exp(2πi c / P)| for each trial period (c relative to its first value)."""
    ph = 2.0 * np.pi * (c[None, :] / periods[:, None])
    return np.hypot(np.cos(ph).mean(axis=1), np.sin(ph).mean(axis=1))


def _fit(c: np.ndarray, period: float) -> tuple[float, float, float, np.ndarray]:
    """One phase-connected LS fit: (phi, P, stderr P, inlier mask)."""
    k = np.round((c - c[0]) / period)
    keep = np.ones(c.size, dtype=bool)
    for _ in range(2):
        kk = k[keep]
        cc = c[keep]
        kbar = kk.mean()
        skk = float(((kk - kbar) ** 2).sum())
        slope = float(((kk - kbar) * (cc - cc.mean())).sum() / skk) if skk > 0 else period
        phi = float(cc.mean() - slope * kbar)
        res = c - (phi + slope * k)
        keep = np.abs(res - np.median(res[keep])) <= OFF_GRID_FRAMES
    kk = k[keep]
    res = c[keep] - (phi + slope * kk)
    dof = max(1, kk.size - 2)
    skk = float(((kk - kk.mean()) ** 2).sum())
    stderr = math.sqrt(float((res**2).sum()) / dof / skk) if skk > 0 else math.inf
    return phi, slope, stderr, keep


def _feasible_rms(c: np.ndarray, period: float, m: int = 200) -> float:
    """RMS distance (frames) from ``period`` to the periods P consistent with change instants
    ``c`` (frames, sorted, inliers) each being the first frame at or after an update
    φ + k·P (P uniform over them): for i < j, (c_j − c_i − 1 − ε)/(k_j − k_i) < P <
    (c_j − c_i + 1 + ε)/(k_j − k_i), k = round((c − c_0)/P), over the pairs of the first and
    the last ``m`` instants and 2m spread evenly over the record. ε = 0 when they are
    consistent so; with update-time jitter, twice the smallest ε (frames) that makes them
    consistent (the pairs' jitter differences exceed what the extreme instants show); 0 when
    even :data:`MAX_JITTER_FRAMES` does not (the scatter then measures the error)."""
    if c.size < 4:
        return 0.0
    idx = np.concatenate((np.arange(min(m, c.size)), np.arange(max(0, c.size - m), c.size),
                          np.linspace(0, c.size - 1, min(c.size, 2 * m)).round()))
    sub = c[np.unique(idx.astype(np.int64))]
    k = np.round((sub - c[0]) / period)
    dk = k[:, None] - k[None, :]
    dc = sub[:, None] - sub[None, :]
    ok = dk > 0
    if not ok.any():
        return 0.0
    dk, dc = dk[ok], dc[ok]

    def bounds(eps: float) -> tuple[float, float]:
        return float(np.max((dc - 1.0 - eps) / dk)), float(np.min((dc + 1.0 + eps) / dk))

    lo, hi = bounds(0.0)
    if hi < lo:
        e_lo, e_hi = 0.0, MAX_JITTER_FRAMES
        if np.subtract(*bounds(e_hi)) > 0.0:
            return 0.0
        for _ in range(24):  # the smallest consistent allowance, to 1e-7 frame
            mid = 0.5 * (e_lo + e_hi)
            e_lo, e_hi = (e_lo, mid) if np.subtract(*bounds(mid)) > 0.0 else (mid, e_hi)
        lo, hi = bounds(min(JITTER_FACTOR * e_hi, MAX_JITTER_FRAMES))
    if hi <= lo:
        return abs(0.5 * (lo + hi) - period)
    a, b = lo - period, hi - period
    return math.sqrt((b**3 - a**3) / (3.0 * (b - a)))


def estimate_update_rate(
    changes: np.ndarray,
    p0_frames: float | None,
    frame_rate_hz: float | None = None,
    min_period_frames: float = 2.0,
) -> UpdateRateEstimate:
    """Update period from change indices ``changes`` (int frame numbers), seeded by ``p0_frames``
    (the cluster mean repeats); see the module docstring."""
    n = int(changes.size)
    if p0_frames is None or n < 8:
        return UpdateRateEstimate(False, "too few value changes", None, None, None, None, None,
                                  n, 0)
    if p0_frames < min_period_frames:
        reason = (
            "reads slower than updates: rate not observable from repeats (see beat)"
            if p0_frames < 1.0 + 1e-9
            else f"fewer than {min_period_frames:g} frames per update: repeats cannot resolve "
            "the update grid (see beat)"
        )
        return UpdateRateEstimate(False, reason, None, None, None, None, None, n, 0)
    c = changes.astype(np.float64) - float(changes[0])
    # 2. Rayleigh fold on the first ~256 updates
    n_head = max(64, int(np.count_nonzero(c <= 256.0 * p0_frames)))
    head = c[:n_head]
    trial = p0_frames * (1.0 + np.linspace(-0.03, 0.03, 1201))
    r = _rayleigh(head, trial)
    period = float(trial[int(np.argmax(r))])
    # 3. phase-connected LS on growing spans
    span = max(float(head[-1]), 16.0 * period)
    while True:
        sel = c[c <= span]
        _, period, stderr, keep = _fit(sel, period)
        if span >= c[-1]:
            break
        span *= 4.0
    stderr = max(stderr, _feasible_rms(c[keep], period))
    coh = float(_rayleigh(c[keep], np.array([period]))[0])
    n_out = int((~keep).sum())
    rate = frame_rate_hz / period if frame_rate_hz else None
    rate_err = rate * stderr / period if rate is not None else None
    return UpdateRateEstimate(True, "ok", period, stderr, rate, rate_err, coh, n, n_out)
