"""A record analysed after each noise-reduction filter of ``AnalysisSettings.filters``.

Each filter (:mod:`benchctl.analysis.filters`) is applied to the analysed record (bench runs:
decoded, torn reads repaired) and its output analysed like the record itself — PSD, noise
density over the *same* band, ADEV with CIs on the same τ grid. Kalman filters with
``from_fit`` take N and K from the record's own fit. Filters are applied one at a time to the
record (not chained).

Each filter's delay and bandwidth are measured (:func:`~benchctl.analysis.filters.
filter_response` on a synthetic record at the record's own rate, N and K — the value of a
supported term, else its upper bound, from the raw record's IEEE 952 fit; without a fit N =
noise density / √2 and K = 0), because a filter that lowers the noise by removing bandwidth
must say so.

**Terms after a filter.** Below its settling τ a filter's output is not a power-law record
(a one-pole low-pass bends the ADEV up to ≈ 16 time constants), and a power-law fit there
turns the bend into terms that are not in the data. So the filtered record is fitted only from
``settled_tau_s`` (:func:`settled_tau`) on: the largest of the raw fit's lower τ, the τ from
which the ADEV ratio out/in of the *measured response* stays within 2 % of its long-τ value
(``FilterResponse.tau_settled_s``), and the same τ for the *record's own* filtered/raw ADEV
ratio (both :func:`~benchctl.analysis.filters.response.settled_from`, ≥ 3 τ points at the long
end). From there on the filtered ADEV is the raw one times a constant, a power law again. The
raw record is refitted over the same τ (``reference_fit``) and each term compared
(:mod:`benchctl.analysis.filters.change`): before = that refit, or the raw record's own fit
for a term the settled range does not resolve; after = the filtered fit, a term it does not
support bounded by the smaller of its bound and :func:`term_bound` (the filtered ADEV over
the raw fit's whole τ range: what the filter left of a term it removed below ``settled_tau_s``).
Without a settled range (the ratio still changes at the longest τ) the filtered record has no
fit (``fit_error`` says why) and every term after is bounded only.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from scipy.special import chdtri

from benchctl.analysis._base import Result, SampleSource
from benchctl.analysis.filters import (
    FilterResponse,
    apply_filter,
    filter_response,
    needs_noise_terms,
    noise_terms_from_fit,
)
from benchctl.analysis.filters.change import (
    BY_BOUND,
    BY_FITS,
    BY_RATIO,
    NOT_RESOLVED,
    Side,
    TermChange,
    bound_side,
    compare,
    side,
)
from benchctl.analysis.filters.response import ADEV_TOLERANCE, settled_from
from benchctl.analysis.fit.ieee952 import fit_bench_poly, fit_ieee952
from benchctl.analysis.fit.model import ENVELOPE_RISK, SYSTEMATIC_FLOOR, term_basis
from benchctl.analysis.settings import AnalysisSettings


@dataclass(frozen=True)
class FilteredAnalysis(Result):
    """One filter: ``label``, its record (parameters, causal, delay s, bandwidth Hz,
    description; no samples), ``analysis`` (a ``RecordingAnalysis`` of its output, g; its
    fits over τ ≥ ``settled_tau_s`` only), ``response`` (its measured delay and bandwidth at
    the record's rate, N and K; None when it could not be measured), ``settled_tau_s`` (s;
    None: not settled within the record), ``settled`` (one sentence: how that τ was found or
    why there is none), ``reference_fit`` (the raw record's IEEE 952 fit over the same τ) and
    ``changes`` (one :class:`~benchctl.analysis.filters.change.TermChange` per term of the
    raw fit)."""

    label: str
    filter: dict[str, Any]
    analysis: Any
    response: FilterResponse | None = None
    settled_tau_s: float | None = None
    settled: str = ""
    reference_fit: Any = None
    changes: tuple[TermChange, ...] = ()


def response_input(rec: Any) -> tuple[float, float]:
    """(N g/√Hz, K g/√s) of the synthetic input :func:`filter_response` is measured on: the
    record's fitted N and K (value, else upper bound); without them N = noise density / √2
    (one-sided ASD = √2·N) and K = 0."""
    terms = noise_terms_from_fit(rec.fit) if rec.fit is not None else {}
    n = terms.get("N", rec.noise_density_ug_rthz * 1e-6 / math.sqrt(2.0))
    return float(n), float(terms.get("K", 0.0))


def settled_tau(raw_allan: Any, filtered_allan: Any, response: FilterResponse | None,
                tau_min_s: float | None) -> tuple[float | None, str]:
    """(τ in s from which the filtered record is fitted, one sentence saying how it was found;
    None and why when there is none). See the module docstring."""
    tol = f"{100 * ADEV_TOLERANCE:g} %"
    if response is not None and response.tau_settled_s is None:
        return None, (f"the filter's ADEV ratio out/in on its measured response still changes "
                      f"by more than {tol} at the longest τ ({float(response.tau_s[-1]):.4g} s)"
                      if response.tau_s.size else "the response has no ADEV")
    if raw_allan.tau_s.shape != filtered_allan.tau_s.shape:
        return None, "the filtered and raw records have different τ grids"
    sel = np.ones(raw_allan.tau_s.shape, dtype=bool)
    if tau_min_s is not None:
        sel = raw_allan.tau_s >= tau_min_s * (1 - 1e-12)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = filtered_allan.adev_g[sel] / raw_allan.adev_g[sel]
    tau_data, final = settled_from(raw_allan.tau_s[sel], ratio)
    if tau_data is None:
        return None, (f"the record's filtered/raw ADEV ratio still changes by more than {tol} "
                      "over its longest τ: no τ of the record is beyond the filter's settling")
    tau_resp = response.tau_settled_s if response is not None else None
    tau_s = max(x for x in (tau_data, tau_resp, tau_min_s) if x is not None)
    on_resp = ("not measured" if tau_resp is None else f"from {tau_resp:.4g} s")
    return tau_s, (f"fitted over τ ≥ {tau_s:.4g} s, where the ADEV ratio filtered/raw stays "
                   f"within {tol} of its long-τ value ({final:.4g}): on the measured response "
                   f"{on_resp}, on the record from {tau_data:.4g} s")


def term_bound(allan: Any, name: str, tau_min_s: float | None,
               tau_max_s: float | None = None) -> float | None:
    """Upper bound (g units) of IEEE 952 term ``name`` alone under ``allan`` over
    ``tau_min_s`` ≤ τ ≤ ``tau_max_s`` (s): the AVAR of a sum of independent noises is at least
    each one's, so no term may exceed any point's one-sided upper limit at the simultaneous
    level 1 − ENVELOPE_RISK (Bonferroni over the points; EDF with the fit's systematic floor,
    as the fit's envelope). Model-free: it holds where the record is not a power law too.
    None without points."""
    sel = np.isfinite(allan.avar_g2) & (allan.avar_g2 > 0) & (allan.edf > 0)
    if tau_min_s is not None:
        sel &= allan.tau_s >= tau_min_s * (1 - 1e-12)
    if tau_max_s is not None:
        sel &= allan.tau_s <= tau_max_s * (1 + 1e-12)
    if not np.any(sel):
        return None
    d, tau = allan.avar_g2[sel], allan.tau_s[sel]
    nu = 1.0 / (1.0 / allan.edf[sel] + SYSTEMATIC_FLOOR**2 / 2.0)
    hi = d * nu / chdtri(nu, 1.0 - ENVELOPE_RISK / d.size)
    return math.sqrt(float(np.min(hi / term_basis(name, tau))))


def term_homes(fit: Any, tau_s: np.ndarray) -> dict[str, tuple[float, float]]:
    """Per supported term of ``fit``, the τ range (s, among ``tau_s`` inside the fit range)
    where it is the largest part of the fitted AVAR — where the record shows it; a supported
    term that is never the largest gets the τ of its largest share."""
    tau = tau_s[(tau_s >= fit.tau_min_s * (1 - 1e-12)) & (tau_s <= fit.tau_max_s * (1 + 1e-12))]
    parts = {n: t.value**2 * term_basis(n, tau) for n, t in fit.terms.items()
             if t.supported and t.value}
    if not parts or tau.size == 0:
        return {}
    stack = np.vstack(list(parts.values()))
    top = np.argmax(stack, axis=0)
    share = stack / np.maximum(stack.sum(axis=0), 1e-300)
    out = {}
    for j, name in enumerate(parts):
        where = tau[top == j] if np.any(top == j) else tau[[int(np.argmax(share[j]))]]
        out[name] = (float(where.min()), float(where.max()))
    return out


def refit(analysis: Any, settings: AnalysisSettings, tau_min_s: float) -> Any:
    """``analysis`` (a ``RecordingAnalysis``) with its IEEE 952 and bench fits redone over
    τ ≥ ``tau_min_s`` (s), as the pipeline makes them."""
    fit = bench = err = None
    try:
        fit = fit_ieee952(analysis.allan, terms=settings.fit_terms, tau_min_s=tau_min_s,
                          tau_max_s=settings.fit_max_tau_s)
        bench = fit_bench_poly(analysis.allan, tau_min_s=tau_min_s,
                               tau_max_s=settings.fit_max_tau_s)
    except ValueError as exc:
        err = f"over τ ≥ {tau_min_s:.4g} s: {exc}"
    return replace(analysis, fit=fit, bench_fit=bench, fit_error=err)


def term_changes(rec: Any, after: Any, reference: Any,
                 tau_s: float | None) -> tuple[TermChange, ...]:
    """Every term of the raw fit before/after one filter: ``rec`` the raw
    ``RecordingAnalysis``, ``after`` the filtered one (fits over τ ≥ ``tau_s``, or none),
    ``reference`` the raw fit over the same τ (None without a settled fit).

    A term the raw record shows (:func:`term_homes`) only below ``tau_s`` — or any term when
    nothing settled — is compared there: before = the raw fit's term, after = the bound
    :func:`term_bound` of the filtered ADEV over the τ where the raw fit shows it (what the
    filter left of it there). Every other term is compared over τ ≥ ``tau_s`` on both sides
    (a term one fit range resolves and another does not is no change the filter made): before
    = the reference's term, after = the filtered fit's, bounded when not supported by the
    smaller of its bound and :func:`term_bound` over those τ. When that leaves a term the raw
    fit supports *not resolved* (the few long-τ points support neither side), it is compared
    through the ADEV ratio over its τ instead (:func:`scaled_change`)."""
    raw = rec.fit
    if raw is None:
        return ()
    fit = after.fit if reference is not None and tau_s is not None else None
    homes = term_homes(raw, rec.allan.tau_s)
    caveat = comparability(reference, fit) if fit is not None else None
    out = []
    for name, raw_t in raw.terms.items():
        home = homes.get(name)
        own = side(raw_t, raw.tau_min_s, raw.tau_max_s, "raw fit")
        above = tau_s is not None and (home is None or home[1] >= tau_s * (1 - 1e-12))
        change = None
        if fit is not None and above and name in fit.terms:
            b = side(reference.terms[name], reference.tau_min_s, reference.tau_max_s,
                     "raw fit over the settled τ")
            env = term_bound(after.allan, name, tau_s, fit.tau_max_s)
            a = side(fit.terms[name], fit.tau_min_s, fit.tau_max_s,
                     "filtered fit over the settled τ", bound=env)
            change = compare(name, raw_t.unit, b, a, caveat, BY_FITS)
        if above and home is not None and (change is None or change.status == NOT_RESOLVED):
            change = (scaled_change(rec.allan, after.allan, name, raw_t.unit, own, home, tau_s)
                      or change)
        if change is None:
            lo, hi = home if home is not None else (raw.tau_min_s, raw.tau_max_s)
            a = bound_side(term_bound(after.allan, name, lo, hi), lo, hi,
                           "filtered ADEV where the raw fit shows the term")
            change = compare(name, raw_t.unit, own, a, basis=BY_BOUND)
        out.append(change)
    return tuple(out)


def scaled_change(raw_allan: Any, filtered_allan: Any, name: str, unit: str, own: Side,
                  home: tuple[float, float], tau_s: float) -> TermChange | None:
    """Term ``name`` (``unit``) that the raw fit supports (``own``) and shows over ``home``
    (s) reaching τ ≥ ``tau_s``, where the fits over the settled τ do not resolve it, compared
    through the ADEV: there the filtered ADEV is the raw one times a constant ρ (settled), so
    after = ρ × the raw term, ρ the geometric mean of the filtered/raw ADEV over the home's
    τ ≥ ``tau_s``, and the after side's 1σ interval the raw one's times ρ — the ratio's
    interval is then ρ·low/high … ρ·high/low, as wide as for two independent estimates with
    the raw term's precision. None without such τ points or without a supported raw term."""
    lo, hi = max(home[0], tau_s), home[1]
    sel = (raw_allan.tau_s >= lo * (1 - 1e-12)) & (raw_allan.tau_s <= hi * (1 + 1e-12))
    with np.errstate(divide="ignore", invalid="ignore"):
        r = filtered_allan.adev_g[sel] / raw_allan.adev_g[sel]
    r = r[np.isfinite(r) & (r > 0)]
    if not own.supported or r.size == 0 or own.value is None:
        return None
    rho = float(np.exp(np.mean(np.log(r))))

    def scaled(v: float | None) -> float | None:
        return None if v is None else rho * v

    a = Side(supported=True, value=scaled(own.value), low=scaled(own.low),
             high=scaled(own.high), upper_bound=None, tau_min_s=lo, tau_max_s=hi,
             source=f"raw fit × the filtered/raw ADEV ratio {rho:.4g} over τ {lo:.4g}–"
                    f"{hi:.4g} s (the fits over the settled τ do not resolve the term)")
    return compare(name, unit, own, a, basis=BY_RATIO)


def comparability(reference: Any, fit: Any) -> str | None:
    """Why the raw and filtered fits over the settled τ cannot show a change (None: they
    can): they support different terms, or one does not describe the data."""
    def names(f: Any) -> list[str]:
        return [n for n, t in f.terms.items() if t.supported]

    bad = [f"{who} χ²/dof {f.chi2_per_dof:.3g}" for who, f in (("raw", reference),
                                                              ("filtered", fit))
           if not f.model_adequate]
    if bad:
        return "the power-law model does not describe the data there (" + ", ".join(bad) + ")"
    if names(reference) != names(fit):
        return (f"the fits support different terms (raw: {', '.join(names(reference)) or '–'}"
                f"; filtered: {', '.join(names(fit)) or '–'})")
    return None


def _measure(spec: Any, rec: Any) -> FilterResponse | None:
    n_in, k_in = response_input(rec)
    try:
        return filter_response(spec, rec.rate_hz, n_g_rthz=n_in, k_g_rts=k_in)
    except (ValueError, ArithmeticError):
        return None


def analyse_filters(
    rec: Any,
    source: SampleSource,
    settings: AnalysisSettings,
    analyse: Callable[[Any, AnalysisSettings, float | None], Any],
) -> tuple[FilteredAnalysis, ...]:
    """Every filter of ``settings.filters`` applied to ``source`` (scale and rate of ``rec``,
    a ``RecordingAnalysis``) and analysed by ``analyse(samples_g, settings, fit_min_tau_s)``
    (called with ``fit_min_tau_s`` = ∞, i.e. without fits: they are made over the settled τ
    only, :func:`refit`), and its terms compared with the raw record's."""
    if not settings.filters:
        return ()
    same = settings.model_copy(update={"filters": (), "density_band_hz": rec.density_band_hz})
    tau_min = rec.fit.tau_min_s if rec.fit is not None else None
    terms = noise_terms_from_fit(rec.fit) if rec.fit is not None else None
    out = []
    for spec in settings.filters:
        if needs_noise_terms(spec) and terms is None:
            raise ValueError(f"filter {spec.name}: from_fit needs the record's IEEE 952 fit, "
                             "which could not be made")
        fr = apply_filter(spec, source, rec.rate_hz, scale=rec.scale_g_per_unit,
                          noise_terms=terms if needs_noise_terms(spec) else None,
                          chunk=settings.chunk_samples)
        resp = _measure(spec, rec)
        # no fit yet (no τ is ≥ ∞): it needs the settled τ, found from this analysis' ADEV
        analysis = analyse(fr.samples_g, same, math.inf)
        label, record = fr.label, fr.to_dict()
        del fr
        tau_s, how = settled_tau(rec.allan, analysis.allan, resp, tau_min)
        if tau_s is None:
            analysis = replace(analysis, fit=None, bench_fit=None, fit_error=how)
        else:
            analysis = refit(analysis, same, tau_s)
        reference = None
        if tau_s is not None and analysis.fit is not None and rec.fit is not None:
            with contextlib.suppress(ValueError):  # same τ points as the filtered fit
                reference = fit_ieee952(rec.allan, terms=same.fit_terms, tau_min_s=tau_s,
                                        tau_max_s=same.fit_max_tau_s)
        out.append(FilteredAnalysis(label=label, filter=record, analysis=analysis,
                                    response=resp, settled_tau_s=tau_s, settled=how,
                                    reference_fit=reference,
                                    changes=term_changes(rec, analysis, reference, tau_s)))
    return tuple(out)
