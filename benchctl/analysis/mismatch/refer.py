"""Referred-to-sensor estimates: the sensor's noise terms that explain the as-sampled fit.

At its fixed point the IEEE 952 fit (:mod:`benchctl.analysis.fit.ieee952`) is linear in the data:
c′ = (GᵀWG)⁻¹GᵀW·d, W = ν/μ² at the fitted curve μ = G·c′ (c′ the squared as-sampled
coefficients, G the IEEE basis over the fit's τ points). The data's expectation is linear in the
sensor's squared coefficients c: E[d] = D·c, D the exact frame AVAR of each unit sensor term
(:func:`benchctl.analysis.mismatch.variogram.frame_avar_terms`: hold, decimation, repaired
torn reads). So E[c′] = A·c with A = (GᵀWG)⁻¹GᵀW·D (:func:`.response.fit_response`), and the
sensor's terms are the non-negative solution of A·c = c′ (NNLS). Off-diagonal A is the
leakage between terms (skip: Q becomes white; hold: the short-τ deficit of N is partly fitted as
B or Q) — a leaked term comes back as 0 with a note instead of a confident wrong value. A term
whose own response A_jj is below :data:`MIN_FACTOR`² (Q in skip) is not referable.

``factor`` = √(c′/c) (as-sampled/sensor, the k′/k actually applied). Uncertainty: the fit's
interval (c′ ± σ′ in squared units, ``low`` = √(c′ − σ′), ``high`` = √(c′ + σ′)) through A⁻¹
(independent terms), plus the update rate's error (solution at f_u ± σ_fu, half the difference)
and, with duplicated frames, half the duplicates' effect as a model error, in quadrature;
``factor_stderr`` holds the last two. The band density: as-sampled / the law's density ratio at
the referred N and Q, interval scaled, the ratio's error in quadrature.

Notes: a correction over :data:`LARGE` (5 %); nothing referred when the update rate is
unresolved or the record kept torn spikes; an update rate not measured in the run; leaked and
not referable terms; duplicated frames; spectral lines (the referred N and density are then
biased high: lines add power the law does not describe).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.optimize import nnls

from benchctl.analysis._base import Result
from benchctl.analysis.fit.model import SYSTEMATIC_FLOOR, term_basis
from benchctl.analysis.mismatch.density import density_ratio
from benchctl.analysis.mismatch.law import (
    MismatchLaw,
    ReadMode,
    Regime,
    duplicate_fraction,
    mismatch_law,
    regime_of,
)
from benchctl.analysis.mismatch.response import fit_response, point_weights
from benchctl.analysis.mismatch.variogram import TERMS, SensorNoise, frame_avar_terms

LARGE = 0.05
MIN_FACTOR = 0.1
DENSITY = "density"


@dataclass(frozen=True)
class Estimate(Result):
    """An as-sampled value with its interval ``low``…``high`` (same unit; None: no interval)."""

    value: float
    low: float | None = None
    high: float | None = None


@dataclass(frozen=True)
class Referred(Result):
    """One referred quantity: ``value`` (None: not referable; 0: explained by the mismatch of
    the other terms), interval ``low``…``high`` in the as-sampled unit; ``factor`` =
    as-sampled/sensor ± ``factor_stderr`` (update rate and model error only)."""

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
    (None: unresolved); ``ratio`` f_r/f_u; ``dup_fraction`` frames duplicated by the repair;
    ``law`` the law at the referred values (None when nothing was referred); ``notes``."""

    frame_rate_hz: float
    update_rate_hz: float | None
    update_rate_stderr_hz: float | None
    ratio: float | None
    regime: Regime | None
    read_mode: ReadMode
    dup_fraction: float
    values: dict[str, Referred]
    law: MismatchLaw | None
    notes: tuple[str, ...]


@dataclass(frozen=True)
class _Setup:
    f_r: float
    tau: np.ndarray
    n_frames: int
    floor: float
    terms: tuple[str, ...]
    c_prime: np.ndarray
    weights: np.ndarray
    mu: np.ndarray
    rho: tuple[float, ...]


def _solve(st: _Setup, f_u: float,
           dup: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(sensor squared coefficients c, referable mask, A⁻¹ on the referable block, A) at f_u."""
    cols = [frame_avar_terms(SensorNoise(rho=st.rho).unit(t), st.tau, st.f_r, f_u, dup)[t]
            for t in st.terms]
    a = fit_response(st.tau, st.mu, st.weights, st.terms, np.column_stack(cols))
    ok = np.diag(a) >= MIN_FACTOR**2
    c = np.zeros(len(st.terms))
    inv = np.zeros((0, 0))
    if ok.any():
        block = a[np.ix_(ok, ok)]
        norm = np.linalg.norm(block, axis=0)
        sol, _ = nnls(block / norm, st.c_prime[ok])
        c[ok] = sol / norm
        inv = np.linalg.inv(block)
    return c, ok, inv, a


def _unreferred(as_sampled: Mapping[str, Estimate]) -> dict[str, Referred]:
    return {k: Referred(k, e, None, None, None, None, None) for k, e in as_sampled.items()}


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
    latch_offset_s: float = 0.0,
    torn_repaired: bool = True,
    band_hz: tuple[float, float] | None = None,
    nperseg: int = 16384,
    floor: float = SYSTEMATIC_FLOOR,
    update_rate_measured: bool = True,
    lines_present: bool = False,
    update_correlation: tuple[float, ...] | None = None,
) -> ReferredEstimates:
    """Refer ``as_sampled`` — the fit's *supported* IEEE terms by name in g units, and
    ``"density"`` (any unit, with ``band_hz``) — to the sensor (module docstring). ``tau_s``:
    the τ points the fit used; ``floor``: its systematic floor; other arguments as
    :func:`benchctl.analysis.mismatch.law.mismatch_law`. ``update_rate_measured`` False when
    f_u is the bench profile's prediction; ``lines_present`` when the record has a comb or the
    fit excluded τ points; ``update_correlation``: the sensor's update autocorrelation at lags
    1, 2, … (:func:`benchctl.analysis.mismatch.law.update_autocorrelation` of its own record;
    None: assumed white to ODR/2, with a note in the skip regime)."""
    names = [n for n in (*TERMS, DENSITY) if n in as_sampled]
    unknown = set(as_sampled) - set(names)
    if unknown:
        raise ValueError(f"unknown estimates {sorted(unknown)} (allowed: Q N B K R density)")
    f_r = float(frame_rate_hz)
    if not update_rate_hz or update_rate_hz <= 0 or not math.isfinite(update_rate_hz):
        return ReferredEstimates(f_r, None, None, None, None, read_mode, 0.0,
                                 _unreferred(as_sampled), None, (
                                     "update rate unresolved: the as-sampled noise terms cannot "
                                     "be referred to the sensor (the mismatch factor needs f_u)",))
    f_u = float(update_rate_hz)
    f_se = float(update_rate_stderr_hz or 0.0)
    dup = duplicate_fraction(read_mode, torn_fraction, f_r, f_u, latch_offset_s)
    if torn_fraction > 0 and not torn_repaired:
        return ReferredEstimates(f_r, f_u, f_se, f_r / f_u, regime_of(f_r, f_u), read_mode, dup,
                                 _unreferred(as_sampled), None, (
                                     "record analysed with its torn reads kept (raw): torn "
                                     "spikes are not described by the mismatch law, nothing "
                                     "was referred",))
    terms = tuple(n for n in names if n != DENSITY and as_sampled[n].value > 0)
    tau = np.asarray(tau_s, dtype=float)
    rho = tuple(float(x) for x in (update_correlation or ()))
    values: dict[str, Referred] = {}
    leaks: dict[str, float] = {}
    sensor = SensorNoise()
    if terms:
        c_prime = np.array([as_sampled[t].value ** 2 for t in terms])
        parts = {t: c * term_basis(t, tau) for t, c in zip(terms, c_prime, strict=True)}
        mu = np.sum(np.stack(list(parts.values())), axis=0)
        ms = np.maximum(np.round(tau * f_r), 1).astype(np.int64)
        st = _Setup(f_r, tau, int(n_frames), floor, terms, c_prime,
                    point_weights(parts, ms, int(n_frames), floor), mu, rho)
        c, ok, inv, a = _solve(st, f_u, dup)
        sys2 = np.zeros(len(terms))
        if f_se > 0:
            hi = _solve(st, f_u + f_se, dup)[0]
            lo = _solve(st, max(f_u - f_se, 1e-9), dup)[0]
            sys2 += ((hi - lo) / 2.0) ** 2
        if dup > 0:
            sys2 += ((c - _solve(st, f_u, 0.0)[0]) / 2.0) ** 2
        sd_prime = np.array([_sd_squared(as_sampled[t]) for t in terms])
        stat2 = np.zeros(len(terms))
        if ok.any():
            stat2[ok] = (inv**2) @ sd_prime[ok] ** 2
        leak = _leak_shares(a, c)
        for j, t in enumerate(terms):
            values[t] = _referred(t, as_sampled[t], c[j], bool(ok[j]), stat2[j], sys2[j])
            if leak[j] > LARGE and values[t].value:
                leaks[t] = float(leak[j])
        sensor = SensorNoise(**{t: math.sqrt(c[j]) for j, t in enumerate(terms)}, rho=rho)
    for n in names:
        if n not in values and n != DENSITY:
            values[n] = Referred(n, as_sampled[n], None, None, None, None, None)
    if DENSITY in names:
        values[DENSITY] = _density(as_sampled[DENSITY], sensor, band_hz, f_r, f_u, f_se,
                                   nperseg, dup)
    law = mismatch_law(sensor, f_r, f_u, tau_s=tau, n_frames=n_frames, fitted_terms=terms,
                       read_mode=read_mode, torn_fraction=torn_fraction,
                       latch_offset_s=latch_offset_s, band_hz=band_hz, nperseg=nperseg,
                       floor=floor) if sensor.N > 0 or sensor.Q > 0 else None
    notes = _notes(values, leaks, f_r / f_u, regime_of(f_r, f_u), dup, update_rate_measured,
                   lines_present)
    if update_correlation is None and regime_of(f_r, f_u) == "skip" and "N" in values:
        notes.append("the sensor's updates are taken as white up to ODR/2 (uncorrelated): a "
                     "sensor filter narrower than ODR/2 (lag-1 correlation ρ₁) aliases less, "
                     "the referred N is then low by about 1 − 1/√(1 + 2ρ₁)")
    return ReferredEstimates(f_r, f_u, f_se, f_r / f_u, regime_of(f_r, f_u), read_mode, dup,
                             {n: values[n] for n in names}, law, tuple(notes))


def _sd_squared(e: Estimate) -> float:
    """σ′ of the squared value from the interval √(c′ ± σ′) (0 without an interval)."""
    if e.low is None or e.high is None:
        return 0.0
    return max(e.high**2 - e.low**2, 0.0) / 2.0


def _referred(name: str, est: Estimate, c: float, ok: bool, stat2: float,
              sys2: float) -> Referred:
    if not ok:
        return Referred(name, est, None, None, None, None, None)
    if c <= 0:
        return Referred(name, est, 0.0, 0.0, math.sqrt(math.sqrt(stat2 + sys2)), None, None)
    sd = math.sqrt(stat2 + sys2)
    factor = est.value / math.sqrt(c)
    f_sd = factor * math.sqrt(sys2) / (2.0 * c)
    low = math.sqrt(max(c - sd, 0.0)) if est.low is not None else None
    high = math.sqrt(c + sd) if est.high is not None else None
    return Referred(name, est, math.sqrt(c), low, high, factor, f_sd)


def _density(est: Estimate, sensor: SensorNoise, band_hz: tuple[float, float] | None,
             f_r: float, f_u: float, f_se: float, nperseg: int, dup: float) -> Referred:
    if band_hz is None:
        raise ValueError("a density estimate needs its band_hz")
    white = sensor if sensor.N > 0 or sensor.Q > 0 else SensorNoise(N=1.0, rho=sensor.rho)

    def ratio(fu: float, d: float) -> float:
        return density_ratio(white, band_hz, f_r, fu, nperseg=nperseg, dup_fraction=d)

    c = ratio(f_u, dup)
    var = 0.0
    if f_se > 0:
        var += ((ratio(f_u + f_se, dup) - ratio(max(f_u - f_se, 1e-9), dup)) / 2.0) ** 2
    if dup > 0:
        var += ((c - ratio(f_u, 0.0)) / 2.0) ** 2
    rc = math.sqrt(var) / c
    v = est.value / c
    low = high = None
    if est.low is not None and est.value > 0:
        low = max(v * (1.0 - math.hypot((est.value - est.low) / est.value, rc)), 0.0)
    if est.high is not None and est.value > 0:
        high = v * (1.0 + math.hypot((est.high - est.value) / est.value, rc))
    return Referred(DENSITY, est, v, low, high, c, math.sqrt(var))


def _leak_shares(a: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Share of each expected c′_j that comes from the other sensor terms (A_jk·c_k, k ≠ j)."""
    total = a @ c
    own = np.diag(a) * c
    return np.where(total > 0, 1.0 - own / np.where(total > 0, total, 1.0), 0.0)


def _notes(values: dict[str, Referred], leaks: dict[str, float], r: float, regime: Regime,
           dup: float, measured: bool, lines: bool) -> list[str]:
    out: list[str] = []
    for n, ref in values.items():
        label = "band density" if n == DENSITY else n
        if ref.value is None:
            why = ("in the skip regime decimated quantization noise is white (it adds to N)"
                   if n == "Q" and regime == "skip" else "the law leaves it no response")
            out.append(f"{label} not referable: {why}")
        elif ref.value == 0.0:
            out.append(f"{label}: the as-sampled {label} is what the mismatch makes of the other "
                       f"terms at f_r/f_u = {r:.3f} ({regime}); no sensor {label} resolved")
        elif ref.factor is not None and abs(ref.factor - 1.0) > LARGE:
            leak = (f"; {100 * leaks[n]:.0f} % of its square is what the mismatch makes of the "
                    "other terms") if n in leaks else ""
            out.append(f"{label}: large mismatch correction, as-sampled/sensor = "
                       f"{ref.factor:.3f} ± {ref.factor_stderr or 0.0:.3f} at f_r/f_u = {r:.3f} "
                       f"({regime}){leak}")
    if not measured:
        out.append("update rate from the bench profile (not measured in this run): the "
                   "correction is only as good as the profile's clock factor")
    if dup > 0:
        out.append(f"torn reads repaired by the previous sample duplicate {100 * dup:.2f} % of "
                   "the frames: included in the law, half its effect counted as model error")
    if lines:
        out.append("spectral lines or a comb in the record: lines add power the law does not "
                   "describe, the referred N and density are biased high")
    return out
