"""Expected metric values (a campaign's ``expect:``), judged per run (``report --check``).

A campaign's ``expect:`` is a list of ``{metric, value, tolerance?, tolerance_pct?, <setting>?
…}``; ``metric`` is one of :data:`benchctl.report.metrics.METRICS`, every other key a sweep
setting (``odr_hz: 25``, ``usart_baud: [19200, 57600]``) restricting the expectation to runs
with those settings. A run meets an expectation when |measured − value| ≤ the larger of
``tolerance`` (metric's unit) and ``tolerance_pct`` % of |value|. Pure: runs and
expectations in, one :class:`ExpectationResult` per (expectation, matching run) out.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from benchctl.report.metrics import unit_of
from benchctl.report.model import CampaignReport, ExpectationResult, RunReport
from benchctl.report.tables import fmt

#: Settings an expectation may select on (the campaign's sweep axes).
SELECTOR_KEYS = ("odr_hz", "spi_hz", "usart_baud", "axis", "range_g", "full_res", "read_mode",
                 "pacing")


@dataclass(frozen=True)
class ExpectSpec:
    """One expectation, normalised from the campaign's model or a plain dict."""

    metric: str
    value: float
    tolerance: float | None = None
    tolerance_pct: float | None = None
    #: setting -> allowed values (empty: every run)
    where: dict[str, list[Any]] = field(default_factory=dict)

    def allowance(self) -> float:
        """Allowed |measured − value| in the metric's unit."""
        pct = 0.0 if self.tolerance_pct is None else abs(self.value) * self.tolerance_pct / 100
        return max(self.tolerance or 0.0, pct)

    def matches(self, settings: dict[str, Any]) -> bool:
        """True when the run's settings match every selector."""
        return all(settings.get(k) in vals for k, vals in self.where.items())

    def describe_where(self) -> str:
        """``odr_hz=25, usart_baud=57600`` (``all runs`` without selectors)."""
        if not self.where:
            return "all runs"
        return ", ".join(f"{k}={'|'.join(fmt(v) for v in vals)}" for k, vals in self.where.items())


def _get(obj: Any, name: str) -> Any:
    return obj.get(name) if isinstance(obj, dict) else getattr(obj, name, None)


def _listed(value: Any) -> list[Any]:
    return list(value) if isinstance(value, list | tuple) else [value]


def normalise(expect: Sequence[Any]) -> list[ExpectSpec]:
    """ExpectSpec for each campaign expectation (dicts or the ``Expectation`` model)."""
    out = []
    for e in expect:
        tol, pct = _get(e, "tolerance"), _get(e, "tolerance_pct")
        where = {k: _listed(_get(e, k)) for k in SELECTOR_KEYS if _get(e, k) is not None}
        out.append(ExpectSpec(metric=str(_get(e, "metric")), value=float(_get(e, "value")),
                              tolerance=None if tol is None else float(tol),
                              tolerance_pct=None if pct is None else float(pct), where=where))
    return out


def evaluate(runs: Sequence[RunReport], expect: Sequence[ExpectSpec]) -> list[ExpectationResult]:
    """Every (expectation, analysed run it selects) pair, by expectation then run order.

    A metric the run has no value for fails (an expectation asks for evidence).
    """
    results = []
    for pos, spec in enumerate(expect):
        allowed = spec.allowance()
        for run in runs:
            if not run.ok or not spec.matches(run.settings):
                continue
            raw = run.metrics.get(spec.metric)
            measured = None if raw is None or math.isnan(float(raw)) else float(raw)
            diff = None if measured is None else measured - spec.value
            pct = None if diff is None or spec.value == 0 else 100 * diff / abs(spec.value)
            ok = diff is not None and abs(diff) <= allowed * (1 + 1e-12)
            results.append(ExpectationResult(
                index=run.index, run_id=run.run_id, metric=spec.metric,
                unit=unit_of(spec.metric), expected=spec.value, measured=measured,
                difference=diff, difference_pct=pct, tolerance=allowed,
                tolerance_pct=spec.tolerance_pct, ok=ok, position=pos,
                measured_uncertainty=run.uncertainty.get(spec.metric)))
    return results


def unmatched(runs: Sequence[RunReport], expect: Sequence[ExpectSpec]) -> list[int]:
    """Positions of expectations no analysed run matches (a mistyped setting, or its runs
    failed): ``--check`` reports them, an expectation without a run is not met."""
    return [i for i, spec in enumerate(expect)
            if not any(r.ok and spec.matches(r.settings) for r in runs)]


def failure_line(res: ExpectationResult) -> str:
    """``run 0 ab12…: repeats = 70, expected 72 ± 1.44 (difference -2, -2.78 %)``."""
    u = f" {res.unit}" if res.unit else ""
    if res.measured is None:
        got = "not computed"
    else:
        pct = "" if res.difference_pct is None else f", {res.difference_pct:+.3g} %"
        got = f"{res.measured:.6g}{u} (difference {res.difference:+.6g}{u}{pct})"
    return (f"run {res.index} {res.run_id}: {res.metric} = {got}, expected "
            f"{res.expected:.6g} ± {res.tolerance:.6g}{u}")


def unmatched_line(pos: int, spec: ExpectSpec) -> str:
    """The ``--check`` line of an expectation no analysed run matches."""
    return (f"expect.{pos} {spec.metric} = {spec.value:g}: no analysed run has "
            f"{spec.describe_where()}")


def check_lines(report: CampaignReport, expect: Sequence[ExpectSpec]) -> list[str]:
    """``EXPECT FAIL`` lines of ``--check``: each breached (run, expectation) of
    ``report.expectations``, and each expectation no analysed run matches."""
    lines = [f"EXPECT FAIL {failure_line(e)}" for e in report.expectations if not e.ok]
    lines += [f"EXPECT FAIL {unmatched_line(i, expect[i])}"
              for i in unmatched(report.runs, expect)]
    return lines
