"""Did a filter change a noise term? The after/before ratio with an interval, and its verdict.

A term *after* a filter comes from the filtered record's IEEE 952 fit over the τ where the
filter has settled (:mod:`benchctl.analysis.filtered`), *before* from the raw record over the
same τ (or, for a term that range does not resolve, the raw record's own fit). Each side is a
1σ interval ``low … high`` (a supported term) or only an upper bound.

Ratio interval (:func:`ratio_interval`) by interval arithmetic on the two 1σ intervals:
[after.low / before.high, after.high / before.low]. The two fits share the record, so they are
correlated — positively, and nearly fully where the filter has settled — and no independent
propagation applies; interval arithmetic needs no correlation: sd(ln a − ln b) ≤ sd(ln a) +
sd(ln b) for any correlation, so the interval is at least as wide as the ratio's own 1σ
interval. It is conservative: for positively correlated fits the ratio's spread is far smaller
(the Monte Carlo in docs/analysis/filters.md measures both).

With one side only bounded the interval is one-sided: after bounded (≤ u) → ratio ≤ u /
before.low; before bounded (≤ u) → ratio ≥ after.low / u.

Verdict (:data:`STATUSES`), from the interval only:

* ``changed`` — the interval excludes 1 (both supported, or a supported after term above the
  before term's bound);
* ``unchanged`` — both supported and the interval contains 1;
* ``removed (bound)`` — after only bounded and its ratio's bound is below 1;
* ``not resolved`` — the interval contains 1 but a side is only bounded (or neither side is
  supported): the data do not tell; also any would-be ``changed`` or ``removed (bound)``
  between two fits that are not comparable (``caveat``: they support different sets of
  terms, so one fit's term absorbs what the other gives another term, or one does not
  describe the data) — a change is claimed only within one model that fits.

Quantities are in g-based units (g/√Hz, g, g/√s, …); a ratio is dimensionless.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from benchctl.analysis._base import Result

CHANGED = "changed"
UNCHANGED = "unchanged"
REMOVED = "removed (bound)"
NOT_RESOLVED = "not resolved"
STATUSES = (CHANGED, UNCHANGED, REMOVED, NOT_RESOLVED)
#: how the two sides were obtained (``TermChange.basis``; :mod:`benchctl.analysis.filtered`)
BY_FITS = "fits over the settled τ"
BY_RATIO = "raw fit × ADEV ratio"
BY_BOUND = "bound where the raw fit shows it"
BASES = (BY_FITS, BY_RATIO, BY_BOUND)


@dataclass(frozen=True)
class Side(Result):
    """One side of the comparison (units of the term): ``value`` with its 1σ interval
    ``low`` … ``high`` when ``supported``, else only ``upper_bound``; ``tau_min_s`` …
    ``tau_max_s`` the τ range (s) of the fit it comes from; ``source`` names that fit."""

    supported: bool
    value: float | None
    low: float | None
    high: float | None
    upper_bound: float | None
    tau_min_s: float | None
    tau_max_s: float | None
    source: str


@dataclass(frozen=True)
class TermChange(Result):
    """Term ``name`` before and after one filter: the two :class:`Side` s, ``ratio`` =
    after/before of the values (None unless both are supported), its interval ``ratio_low`` …
    ``ratio_high`` (None: unbounded on that side; see the module docstring) and ``status``
    (one of :data:`STATUSES`); ``caveat``: why the two fits are not comparable (None: they
    are); ``basis``: how the sides were obtained (one of :data:`BASES`, "" when not said)."""

    name: str
    unit: str
    status: str
    before: Side
    after: Side
    ratio: float | None
    ratio_low: float | None
    ratio_high: float | None
    caveat: str | None = None
    basis: str = ""


def side(term: Any, tau_min_s: float | None, tau_max_s: float | None, source: str,
         bound: float | None = None) -> Side:
    """A :class:`Side` from a fit's ``NoiseTerm`` (duck-typed); ``bound``, when given and the
    term is not supported, replaces its upper bound if smaller (another valid bound)."""
    ub = term.upper_bound
    if not term.supported and bound is not None:
        ub = bound if ub is None else min(ub, bound)
    return Side(supported=bool(term.supported and term.value is not None),
                value=term.value if term.supported else None,
                low=term.low if term.supported else None,
                high=term.high if term.supported else None,
                upper_bound=None if term.supported else ub, tau_min_s=tau_min_s,
                tau_max_s=tau_max_s, source=source)


def bound_side(bound: float | None, tau_min_s: float | None, tau_max_s: float | None,
               source: str) -> Side:
    """A side known only by an upper bound (None: not even that)."""
    return Side(supported=False, value=None, low=None, high=None, upper_bound=bound,
                tau_min_s=tau_min_s, tau_max_s=tau_max_s, source=source)


def _div(a: float | None, b: float | None) -> float | None:
    """a / b; None when a is unknown, or b is unknown or 0 (unbounded)."""
    if a is None or b is None or b <= 0.0 or not math.isfinite(b):
        return None
    return a / b


def ratio_interval(after: Side, before: Side) -> tuple[float | None, float | None, float | None]:
    """(ratio, low, high) of after/before (see the module docstring; None = unknown or
    unbounded on that side; a bounded after side gives low = 0)."""
    if after.supported and before.supported:
        return (_div(after.value, before.value), _div(after.low, before.high) or 0.0,
                _div(after.high, before.low))
    if after.supported:
        return None, _div(after.low, before.upper_bound), None
    if before.supported and after.upper_bound is not None:
        return None, 0.0, _div(after.upper_bound, before.low)
    return None, None, None


def verdict(after: Side, before: Side, low: float | None, high: float | None) -> str:
    """The status of the ratio interval ``low`` … ``high`` (:data:`STATUSES`)."""
    if (low is not None and low > 1.0) or (high is not None and high < 1.0):
        return REMOVED if not after.supported else CHANGED
    if after.supported and before.supported:
        return UNCHANGED
    return NOT_RESOLVED


def compare(name: str, unit: str, before: Side, after: Side,
            caveat: str | None = None, basis: str = "") -> TermChange:
    """The :class:`TermChange` of term ``name`` (``unit``) from its two sides (obtained as
    ``basis`` says); with a ``caveat`` (the fits are not comparable) a change is not claimed:
    ``not resolved``."""
    ratio, low, high = ratio_interval(after, before)
    status = verdict(after, before, low, high)
    if caveat is not None and status in (CHANGED, REMOVED):
        status = NOT_RESOLVED
    return TermChange(name=name, unit=unit, status=status, before=before, after=after,
                      ratio=ratio, ratio_low=low, ratio_high=high, caveat=caveat,
                      basis=basis)
