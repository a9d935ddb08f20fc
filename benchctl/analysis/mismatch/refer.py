"""Referred-to-sensor estimates: the as-sampled noise terms divided by the mismatch law's factor.

For each as-sampled estimate k′ (IEEE term or band density, value with an interval) the sensor's
value is k = k′/c, c = the law's expected k′/k (:func:`benchctl.analysis.mismatch.law
.mismatch_law`) for this run's read rate, update rate, read mode, torn fraction, τ points and
density band. The law depends weakly on the sensor's own mixture of terms, so c is found by
fixed-point iteration from the as-sampled values (k ← k′/c(k), to 10⁻⁶).

Uncertainty of c (``factor_stderr``): from the update rate's standard error, c(f_u ± σ) by
central difference, plus (pair reads, skip regime) half the effect of the torn-read duplicates
as a model error; both in quadrature. The referred interval is the as-sampled interval divided
by c with the relative error of c added in quadrature to each side.

Notes (one sentence each): a correction over :data:`LARGE` (5 %); no correction when the update
rate is unresolved or when the record kept torn spikes (raw analysis); an update rate that was
not measured in the run; Q not referable where the law sends it to ≈ 0 (skip: decimated
quantization noise is white); spectral lines or a comb in the record (lines add power the law
does not describe: the referred N and density are then biased high).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from benchctl.analysis._base import Result
from benchctl.analysis.fit.model import SYSTEMATIC_FLOOR
from benchctl.analysis.mismatch.law import MismatchLaw, ReadMode, Regime, mismatch_law, regime_of
from benchctl.analysis.mismatch.variogram import TERMS, SensorNoise

LARGE = 0.05
MIN_FACTOR = 0.1
MAX_ITER = 30
DENSITY = "density"


@dataclass(frozen=True)
class Estimate(Result):
    """An as-sampled value with its interval ``low``…``high`` (same unit; None: no interval)."""

    value: float
    low: float | None = None
    high: float | None = None


@dataclass(frozen=True)
class Referred(Result):
    """One referred quantity: ``value`` (None: not referable), interval ``low``…``high`` in the
    as-sampled unit; ``factor`` c = as-sampled/sensor used, ± ``factor_stderr``."""

    name: str
    as_sampled: Estimate
    value: float | None
    low: float | None
    high: float | None
    factor: float | None
    factor_stderr: float | None


@dataclass(frozen=True)
class ReferredEstimates(Result):
    """Referred-to-sensor values by name (``Q``, ``N``, ``B``, ``K``, ``R``, ``density``) for a
    run at ``frame_rate_hz`` with updates at ``update_rate_hz`` ± ``update_rate_stderr_hz``
    (None: unresolved); ``ratio`` f_r/f_u; ``law`` the law at the referred values; ``notes``."""

    frame_rate_hz: float
    update_rate_hz: float | None
    update_rate_stderr_hz: float | None
    ratio: float | None
    regime: Regime | None
    read_mode: ReadMode
    values: dict[str, Referred]
    law: MismatchLaw | None
    notes: tuple[str, ...]


def _unreferred(as_sampled: Mapping[str, Estimate]) -> dict[str, Referred]:
    return {k: Referred(k, e, None, None, None, None, None) for k, e in as_sampled.items()}


def _factors(law: MismatchLaw, names: list[str]) -> dict[str, float | None]:
    out: dict[str, float | None] = {n: law.k_ratio.get(n) for n in names if n != DENSITY}
    if DENSITY in names:
        out[DENSITY] = law.density_ratio
    return out


def refer_to_sensor(
    as_sampled: Mapping[str, Estimate],
    *,
    frame_rate_hz: float,
    update_rate_hz: float | None,
    update_rate_stderr_hz: float | None,
    n_frames: int,
    tau_s: np.ndarray,
    read_mode: ReadMode,
    torn_fraction: float = 0.0,
    torn_repaired: bool = True,
    band_hz: tuple[float, float] | None = None,
    nperseg: int = 16384,
    floor: float = SYSTEMATIC_FLOOR,
    update_rate_measured: bool = True,
    lines_present: bool = False,
) -> ReferredEstimates:
    """Refer ``as_sampled`` (IEEE terms in g units by name; ``"density"`` in any unit, with
    ``band_hz``) to the sensor. Arguments as :func:`mismatch_law`; ``update_rate_measured``
    False when f_u is the bench profile's prediction; ``lines_present`` when the record has a
    comb or the fit excluded τ points (notes only). Terms the fit did not support are left out."""
    names = [n for n in (*TERMS, DENSITY) if n in as_sampled]
    unknown = set(as_sampled) - set(names)
    if unknown:
        raise ValueError(f"unknown estimates {sorted(unknown)} (allowed: Q N B K R density)")
    notes: list[str] = []
    if not update_rate_hz or update_rate_hz <= 0 or not math.isfinite(update_rate_hz):
        notes.append("update rate unresolved: the as-sampled noise terms cannot be referred to "
                     "the sensor (the mismatch factor needs f_u)")
        return ReferredEstimates(frame_rate_hz, None, None, None, None, read_mode,
                                 _unreferred(as_sampled), None, tuple(notes))
    if torn_fraction > 0 and not torn_repaired:
        notes.append("record analysed with its torn reads kept (raw): torn spikes are not "
                     "described by the mismatch law, nothing was referred")
        return ReferredEstimates(frame_rate_hz, update_rate_hz, update_rate_stderr_hz,
                                 frame_rate_hz / update_rate_hz,
                                 regime_of(frame_rate_hz, update_rate_hz), read_mode,
                                 _unreferred(as_sampled), None, tuple(notes))
    terms = [n for n in names if n != DENSITY]
    guess = SensorNoise(**{n: as_sampled[n].value for n in terms if as_sampled[n].value > 0})

    def law_at(f_u: float, s: SensorNoise, dup: bool = True) -> MismatchLaw:
        return mismatch_law(s, frame_rate_hz, f_u, tau_s=tau_s, n_frames=n_frames,
                            fitted_terms=terms, read_mode=read_mode,
                            torn_fraction=torn_fraction if dup else 0.0,
                            band_hz=band_hz if DENSITY in names else None, nperseg=nperseg,
                            floor=floor)

    sensor = guess
    law = law_at(update_rate_hz, sensor)
    for _ in range(MAX_ITER):
        new = {n: as_sampled[n].value / c for n in terms
               if (c := law.k_ratio.get(n)) and c > MIN_FACTOR and as_sampled[n].value > 0}
        nxt = replace(guess, **new)
        done = all(math.isclose(nxt.get(n), sensor.get(n), rel_tol=1e-6) for n in TERMS)
        sensor = nxt
        law = law_at(update_rate_hz, sensor)
        if done:
            break
    factors = _factors(law, names)
    se = {n: 0.0 for n in names}
    if update_rate_stderr_hz and update_rate_stderr_hz > 0:
        h = float(update_rate_stderr_hz)
        up = _factors(law_at(update_rate_hz + h, sensor), names)
        dn = _factors(law_at(max(update_rate_hz - h, 1e-9), sensor), names)
        for n in names:
            if up[n] is not None and dn[n] is not None:
                se[n] = abs(float(up[n]) - float(dn[n])) / 2.0  # type: ignore[arg-type]
    if law.dup_fraction > 0:
        nodup = _factors(law_at(update_rate_hz, sensor, dup=False), names)
        for n in names:
            if factors[n] is not None and nodup[n] is not None:
                se[n] = math.hypot(se[n], abs(float(factors[n]) - float(nodup[n])) / 2.0)  # type: ignore[arg-type]
    values = {n: _refer(n, as_sampled[n], factors[n], se[n]) for n in names}
    notes.extend(_notes(values, law, update_rate_measured, lines_present))
    f_se = None if update_rate_stderr_hz is None else float(update_rate_stderr_hz)
    return ReferredEstimates(frame_rate_hz, float(update_rate_hz), f_se, law.ratio, law.regime,
                             read_mode, values, law, tuple(notes))


def _refer(name: str, est: Estimate, c: float | None, c_se: float) -> Referred:
    if c is None or not math.isfinite(c) or c <= MIN_FACTOR:
        return Referred(name, est, None, None, None, c, None)
    v = est.value / c
    rc = c_se / c
    low = high = None
    if est.low is not None and est.value > 0:
        low = v * (1.0 - math.hypot((est.value - est.low) / est.value, rc))
    if est.high is not None and est.value > 0:
        high = v * (1.0 + math.hypot((est.high - est.value) / est.value, rc))
    return Referred(name, est, v, low if low is None else max(low, 0.0), high, c, c_se)


def _notes(values: dict[str, Referred], law: MismatchLaw, measured: bool,
           lines: bool) -> list[str]:
    out: list[str] = []
    r = law.ratio
    for n, ref in values.items():
        label = "band density" if n == DENSITY else n
        if ref.value is None:
            if n == "Q" and law.regime == "skip":
                out.append("Q not referable: in the skip regime decimated quantization noise "
                           "is white (it adds to N)")
            else:
                out.append(f"{label} not referable: the law leaves no {label} in the record "
                           f"(factor {ref.factor})")
        elif ref.factor is not None and abs(ref.factor - 1.0) > LARGE:
            out.append(f"{label}: large mismatch correction, as-sampled/sensor = "
                       f"{ref.factor:.3f} ± {ref.factor_stderr or 0.0:.3f} at f_r/f_u = {r:.3f} "
                       f"({law.regime})")
    if not measured:
        out.append("update rate from the bench profile (not measured in this run): the "
                   "correction is only as good as the profile's clock factor")
    if law.dup_fraction > 0:
        out.append(f"torn reads repaired by the previous sample duplicate "
                   f"{100 * law.dup_fraction:.2f} % of the frames (skip regime): included in "
                   "the factor, half its effect counted as model uncertainty")
    if lines:
        out.append("spectral lines or a comb in the record: lines add power the law does not "
                   "describe, the referred N and density are biased high")
    return out
