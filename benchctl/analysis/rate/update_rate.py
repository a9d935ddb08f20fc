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
   reject |residual - median| > 0.75 frame (torn fragments), refit; repeat on spans growing ×4
   until the whole record is used. Standard error from the residual scatter.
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
        keep = np.abs(res - np.median(res[keep])) <= 0.75
    kk = k[keep]
    res = c[keep] - (phi + slope * kk)
    dof = max(1, kk.size - 2)
    skk = float(((kk - kk.mean()) ** 2).sum())
    stderr = math.sqrt(float((res**2).sum()) / dof / skk) if skk > 0 else math.inf
    return phi, slope, stderr, keep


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
    coh = float(_rayleigh(c[keep], np.array([period]))[0])
    n_out = int((~keep).sum())
    rate = frame_rate_hz / period if frame_rate_hz else None
    rate_err = rate * stderr / period if rate is not None else None
    return UpdateRateEstimate(True, "ok", period, stderr, rate, rate_err, coh, n, n_out)
