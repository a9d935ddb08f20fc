"""The mismatch law: expected as-sampled noise coefficients k′ against the sensor's own k.

:func:`mismatch_law` composes the room: the frame record's exact expected AVAR
(:mod:`.variogram`: zero-order hold, decimation, repaired torn reads), the coefficients the
IEEE 952 fit returns on it over the fit's τ points (:mod:`.response`) and the band density
(:mod:`.density`). Ratios k′/k are those coefficients over the sensor's; the density ratio is
the expected median ASD over the band divided by the sensor's own over the same band (√2·N
for white noise).

Regimes (ratio r = f_r/f_u): ``hold`` r > 1 + :data:`NEAR_SYNC`, ``skip`` r < 1 − NEAR_SYNC,
``near-synchronous`` between (the white bias |√(1/r) − 1| is < 1.3 % there).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from benchctl.analysis._base import Result
from benchctl.analysis.allan.core import tau_grid
from benchctl.analysis.fit.model import SYSTEMATIC_FLOOR
from benchctl.analysis.mismatch.density import density_ratio
from benchctl.analysis.mismatch.response import expected_fit, point_weights
from benchctl.analysis.mismatch.variogram import (
    TERMS,
    SensorNoise,
    frame_avar_terms,
    sensor_avar,
)

NEAR_SYNC = 0.025
ReadMode = Literal["pair", "burst"]
Regime = Literal["hold", "near-synchronous", "skip"]


def regime_of(frame_rate_hz: float, update_rate_hz: float) -> Regime:
    """``hold`` (reads faster than updates), ``skip`` (slower) or ``near-synchronous``."""
    r = frame_rate_hz / update_rate_hz
    return "hold" if r > 1 + NEAR_SYNC else "skip" if r < 1 - NEAR_SYNC else "near-synchronous"


def duplicate_fraction(read_mode: ReadMode, torn_fraction: float, frame_rate_hz: float,
                       update_rate_hz: float, latch_offset_s: float = 0.0) -> float:
    """Share of frames the torn-read repair turns into a copy of *another* update: a torn frame
    k straddles an update ε ∈ (0, Δ) after its DATAx0 latch (Δ = ``latch_offset_s``, the pair
    mode's DATAx1 delay); frame k − 1 saw the same update as frame k only when T_u − T_r > ε.
    So the torn fraction × clip(1 − (T_u − T_r)/Δ, 0, 1): all of it when f_u ≥ f_r, none in
    the hold regime proper (T_u − T_r ≫ Δ), part of it near synchronism; 0 with burst reads."""
    if read_mode not in ("pair", "burst"):
        raise ValueError(f"read_mode {read_mode!r} not allowed (pair, burst)")
    if not 0.0 <= torn_fraction < 0.5:
        raise ValueError(f"torn_fraction must be in [0, 0.5), got {torn_fraction!r}")
    if read_mode == "burst" or torn_fraction == 0.0:
        return 0.0
    if update_rate_hz >= frame_rate_hz:
        return float(torn_fraction)
    gap = 1.0 / update_rate_hz - 1.0 / frame_rate_hz
    if latch_offset_s <= 0.0:
        return 0.0
    return float(torn_fraction) * min(1.0, max(0.0, 1.0 - gap / latch_offset_s))


def fit_taus(n_frames: int, frame_rate_hz: float, *, tau_min_s: float | None = None,
             tau_max_s: float | None = None, grid: str = "octave", per_decade: int = 10,
             cap_fraction: float = 0.25) -> np.ndarray:
    """τ points (s) the pipeline's fit uses: the Allan grid of ``n_frames`` frames cut to
    [tau_min_s, tau_max_s] (settings ``tau_grid``, ``tau_per_decade``, ``tau_cap_fraction``)."""
    ms = tau_grid(n_frames, grid, per_decade, cap_fraction)  # type: ignore[arg-type]
    tau = ms / frame_rate_hz
    sel = np.ones(tau.size, dtype=bool)
    if tau_min_s is not None:
        sel &= tau >= tau_min_s * (1 - 1e-12)
    if tau_max_s is not None:
        sel &= tau <= tau_max_s * (1 + 1e-12)
    return tau[sel]


@dataclass(frozen=True)
class MismatchLaw(Result):
    """Expected as-sampled values for a sensor noise ``sensor`` read at ``frame_rate_hz`` from
    updates at ``update_rate_hz`` (Hz). ``ratio`` = f_r/f_u; ``expected`` the coefficients the
    fit returns on average over ``tau_s`` (s) with ``fitted_terms``; ``k_ratio`` expected/sensor
    per fitted term (None where the sensor's term is 0); ``avar_ratio`` frame/sensor AVAR at
    ``tau_s``; ``density_ratio`` expected band density / the sensor's own (None: no band)."""

    frame_rate_hz: float
    update_rate_hz: float
    ratio: float
    regime: Regime
    read_mode: ReadMode
    dup_fraction: float
    sensor: SensorNoise
    fitted_terms: tuple[str, ...]
    expected: dict[str, float]
    k_ratio: dict[str, float | None]
    tau_s: np.ndarray
    avar_ratio: np.ndarray
    density_band_hz: tuple[float, float] | None
    density_ratio: float | None


def mismatch_law(
    sensor: SensorNoise,
    frame_rate_hz: float,
    update_rate_hz: float,
    *,
    tau_s: np.ndarray,
    n_frames: int,
    fitted_terms: Sequence[str] | None = None,
    read_mode: ReadMode = "burst",
    torn_fraction: float = 0.0,
    latch_offset_s: float = 0.0,
    band_hz: tuple[float, float] | None = None,
    nperseg: int = 16384,
    floor: float = SYSTEMATIC_FLOOR,
) -> MismatchLaw:
    """The law for one run (see the module docstring). ``tau_s``: the fit's τ points
    (:func:`fit_taus`); ``n_frames``: record length (EDF of the points); ``fitted_terms``: the
    terms the fit kept (default: the sensor's non-zero ones); ``torn_fraction``: torn reads per
    frame, repaired (pair reads), ``latch_offset_s`` the pair mode's DATAx1 delay
    (:func:`duplicate_fraction`); ``band_hz``/``nperseg``: the density band and Welch length."""
    f_r, f_u = float(frame_rate_hz), float(update_rate_hz)
    if f_r <= 0 or f_u <= 0:
        raise ValueError(f"rates must be positive, got f_r={f_r!r}, f_u={f_u!r} Hz")
    terms = tuple(t for t in TERMS if t in (fitted_terms if fitted_terms is not None
                                            else [n for n in TERMS if sensor.get(n) > 0]))
    dup = duplicate_fraction(read_mode, torn_fraction, f_r, f_u, latch_offset_s)
    tau = np.asarray(tau_s, dtype=float)
    parts = frame_avar_terms(sensor, tau, f_r, f_u, dup)
    frame = np.sum(np.stack(list(parts.values())), axis=0)
    ref = sensor_avar(sensor, tau)
    expected: dict[str, float] = {}
    if terms and tau.size:
        ms = np.maximum(np.round(tau * f_r), 1).astype(np.int64)
        present = {n: p for n, p in parts.items() if np.any(p > 0)} or {"N": frame}
        w = point_weights(present, ms, n_frames, floor)
        expected = expected_fit(tau, frame, w, terms)
    k_ratio = {t: (expected[t] / sensor.get(t) if sensor.get(t) > 0 else None) for t in expected}
    dens = None
    if band_hz is not None:
        white = sensor if sensor.N > 0 or sensor.Q > 0 else SensorNoise(N=1.0, rho=sensor.rho)
        dens = density_ratio(white, band_hz, f_r, f_u, nperseg=nperseg, dup_fraction=dup)
    return MismatchLaw(
        frame_rate_hz=f_r, update_rate_hz=f_u, ratio=f_r / f_u, regime=regime_of(f_r, f_u),
        read_mode=read_mode, dup_fraction=dup, sensor=sensor, fitted_terms=terms,
        expected=expected, k_ratio=k_ratio, tau_s=tau,
        avar_ratio=np.where(ref > 0, frame / np.where(ref > 0, ref, 1.0), np.nan),
        density_band_hz=None if band_hz is None else (float(band_hz[0]), float(band_hz[1])),
        density_ratio=dens,
    )


def update_autocorrelation(updates: np.ndarray, max_lag: int = 4) -> tuple[float, ...]:
    """Correlation of the *white* part of a sensor's own update sequence (one value per update)
    at lags 1 … ``max_lag``, from its variogram: ρ_j = 1 − γ(j)/γ(2·max_lag). The slow terms
    (flicker, random walk, low lines) barely grow between those lags, so they cancel; feed the
    result to :func:`benchctl.analysis.mismatch.refer.refer_to_sensor` (``update_correlation``)."""
    y = np.asarray(updates, dtype=float)
    far = 2 * max_lag
    if max_lag < 1 or y.size < 100 * far:
        raise ValueError(f"need max_lag >= 1 and at least {100 * far} updates, got {y.size}")
    gamma = [0.5 * float(np.mean((y[j:] - y[:-j]) ** 2)) for j in range(1, far + 1)]
    return tuple(1.0 - g / gamma[-1] for g in gamma[:max_lag])
