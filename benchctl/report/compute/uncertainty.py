"""How well each reported number is known: :class:`~benchctl.report.model.Uncertainty` from the
analysis results (what each interval is and where it comes from: docs/report.md, *Uncertainties*).

Every interval here is one the analysis library computed — the fit terms' 1σ intervals and
upper bounds (:class:`benchctl.analysis.fit.model.NoiseTerm`), the Allan deviation's interval
per τ, the standard errors of the update-rate fit, the beat and the comb spacing, the noise
density's interval — converted to the report's µg-based units. Two are derived from analysis
numbers by definition, not by statistics: the bound of the paper's integer-repeat formula and
the τ range of the ADEV minimum.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from benchctl.report.model import FitTerm, Uncertainty

UG = 1e6  # g -> µg


def stderr(se: float | None) -> Uncertainty | None:
    """A 1σ standard error (None, NaN or negative: none)."""
    if se is None or not math.isfinite(se) or se < 0:
        return None
    return Uncertainty("stderr", stderr=float(se))


def interval(low: float | None, high: float | None, confidence: float,
             dof: float | None = None) -> Uncertainty | None:
    """A two-sided ``confidence`` interval (None unless both ends are finite)."""
    if low is None or high is None or not (math.isfinite(low) and math.isfinite(high)):
        return None
    return Uncertainty("interval", low=float(low), high=float(high),
                       confidence=float(confidence), dof=dof)


def term(t: Any, scale: float = UG) -> Uncertainty | None:
    """A :class:`~benchctl.analysis.fit.model.NoiseTerm` (g units) in µg units: its 1σ interval
    when supported, else its upper bound (``supported`` False)."""
    if t.supported and t.value is not None:
        lo = None if t.low is None else t.low * scale
        hi = None if t.high is None else t.high * scale
        u = interval(lo, hi, 0.683)
        return None if u is None else replace(u, supported=True)
    if t.upper_bound is not None:
        return Uncertainty("upper_bound", upper_bound=t.upper_bound * scale, supported=False)
    return None


def fit_term(name: str, t: Any, unit: str) -> FitTerm:
    """The report's :class:`~benchctl.report.model.FitTerm` of a NoiseTerm (µg units)."""
    def ug(v: float | None) -> float | None:
        return None if v is None else v * UG

    ok = bool(t.supported and t.value is not None)
    return FitTerm(name, ug(t.value) if ok else None, unit, ug(t.low) if ok else None,
                   ug(t.high) if ok else None, None if ok else ug(t.upper_bound), ok)


def scaled(u: Uncertainty | None, factor: float) -> Uncertainty | None:
    """``u`` of a quantity multiplied by ``factor`` > 0 (e.g. √2 · N)."""
    if u is None:
        return None

    def f(v: float | None) -> float | None:
        return None if v is None else v * factor

    return Uncertainty(u.kind, stderr=f(u.stderr), low=f(u.low), high=f(u.high),
                       confidence=u.confidence, upper_bound=f(u.upper_bound),
                       supported=u.supported, dof=u.dof)


def minimum_interval(av: Any) -> Uncertainty | None:
    """The analysis' interval of the ADEV minimum (``AllanResult.minimum``, an
    :class:`~benchctl.analysis.allan.limits.AdevMinimum`: ``low_g``…``high_g`` in g at its
    ``confidence``) in µg; None when the analysis has none (then :func:`adev_minimum` states
    the ADEV interval at the minimum's τ)."""
    m = getattr(av, "minimum", None)
    if m is None or not (math.isfinite(m.low_g) and math.isfinite(m.high_g)):
        return None
    return interval(float(m.low_g) * UG, float(m.high_g) * UG, float(m.confidence))


def adev_minimum(av: Any) -> tuple[int, Uncertainty | None, Uncertainty | None] | None:
    """(index of the ADEV minimum, its interval in µg, the τ range in s) of an
    :class:`~benchctl.analysis.allan.deviation.AllanResult`; None without a finite ADEV. The
    minimum is the analysis' (``AllanResult.minimum``: over the τ its intervals describe,
    e.g. above held samples) when it has one, else the smallest point. The interval is the
    analysis' interval of the minimum (:func:`minimum_interval`) when it has one, else the
    ADEV interval at the minimum's τ (the minimum over τ is biased low: that interval does
    not include the selection).

    The τ range (kind ``range``) spans the contiguous τ points around the minimum whose ADEV
    interval reaches below the top of the minimum's (the minimum's own τ alone when no
    neighbour's does)."""
    dev = np.asarray(av.adev_g, dtype=float)
    if not dev.size or not np.any(np.isfinite(dev)):
        return None
    k = int(np.nanargmin(dev))
    m = getattr(av, "minimum", None)
    if m is not None:  # the analysis' minimum (over the τ its intervals describe)
        k = int(np.argmin(np.abs(np.asarray(av.tau_s, dtype=float) - m.tau_s)))
    lo_g, hi_g = np.asarray(av.ci_low_g, dtype=float), np.asarray(av.ci_high_g, dtype=float)
    ci = minimum_interval(av)
    if ci is None:
        ci = interval(lo_g[k] * UG, hi_g[k] * UG, float(av.confidence))
    tau = np.asarray(av.tau_s, dtype=float)
    if not math.isfinite(hi_g[k]):
        return k, ci, None
    overlaps = np.isfinite(lo_g) & (lo_g <= hi_g[k])
    a = b = k
    while a > 0 and overlaps[a - 1]:
        a -= 1
    while b < tau.size - 1 and overlaps[b + 1]:
        b += 1
    return k, ci, Uncertainty("range", low=float(tau[a]), high=float(tau[b]))


def repeats_bound(payload_bits_per_s: float | None, repeats: int | None) -> Uncertainty | None:
    """Bound of the paper's payload / (24 · repeats) with the integer repeat count L: the
    true frames per update P lies within (L − 1, L + 1) (L is ⌊P⌋ or ⌈P⌉), so the update rate
    within payload / (24 (L ± 1)) (Hz; None for L < 2, where the formula is not used)."""
    if not payload_bits_per_s or repeats is None or repeats < 2:
        return None
    return Uncertainty("bound", low=payload_bits_per_s / (24.0 * (repeats + 1)),
                       high=payload_bits_per_s / (24.0 * (repeats - 1)))
