"""Pass/fail limits on report metrics (``benchctl report --check``).

A campaign's ``limits:`` is a list of ``{metric, axis?, max?, min?}``; ``metric`` is one of
the names in :data:`benchctl.report.metrics.METRICS` (documented in docs/report.md).
``axis`` restricts a limit to runs of that axis. Pure: runs and limits in, failures out.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from benchctl.campaign.validation import field_path
from benchctl.errors import ConfigError
from benchctl.report.metrics import METRICS, renamed_hint
from benchctl.report.model import RunReport


@dataclass(frozen=True)
class LimitSpec:
    """One limit, normalised from the campaign's model or a plain dict."""

    metric: str
    axis: str | None = None
    max: float | None = None
    min: float | None = None

    def describe(self) -> str:
        """``≤ 300`` / ``≥ 1`` / ``1 … 300`` in the metric's unit."""
        unit = METRICS[self.metric].unit if self.metric in METRICS else ""
        u = f" {unit}" if unit else ""
        if self.min is not None and self.max is not None:
            return f"{self.min:g} … {self.max:g}{u}"
        if self.max is not None:
            return f"≤ {self.max:g}{u}"
        return f"≥ {self.min:g}{u}"


@dataclass(frozen=True)
class LimitFailure:
    """A run whose metric value violates a limit (value None: metric could not be computed)."""

    run_id: str
    index: int
    metric: str
    value: float | None
    limit: LimitSpec

    def line(self) -> str:
        """One line for people: run id, metric, value, limit."""
        unit = METRICS[self.metric].unit
        u = f" {unit}" if unit else ""
        val = "not computed" if self.value is None else f"{self.value:.6g}{u}"
        axis = f" (axis {self.limit.axis})" if self.limit.axis else ""
        return (f"run {self.index} {self.run_id}: {self.metric}{axis} = {val}, "
                f"limit {self.limit.describe()}")


def _get(obj: Any, name: str) -> Any:
    return obj.get(name) if isinstance(obj, dict) else getattr(obj, name, None)


def normalise(limits: Sequence[Any]) -> list[LimitSpec]:
    """LimitSpec for each campaign limit (dicts or the campaign room's ``Limit`` model)."""
    out = []
    for lim in limits:
        mx, mn = _get(lim, "max"), _get(lim, "min")
        out.append(LimitSpec(metric=str(_get(lim, "metric")), axis=_get(lim, "axis"),
                             max=None if mx is None else float(mx),
                             min=None if mn is None else float(mn)))
    return out


def unknown_metrics(limits: Sequence[Any]) -> list[tuple[int, str]]:
    """(position in the list, name) of every limit whose metric is not a report metric."""
    return [(i, lim.metric) for i, lim in enumerate(limits) if lim.metric not in METRICS]


def check_known(limits: Sequence[Any], where: Any = None, section: str = "limits") -> None:
    """Raise ConfigError (exit 2) naming every unknown metric name, one line each.

    ``where(loc) -> "file:line:col"`` locates ``(section, i, "metric")`` in the campaign file
    (e.g. :meth:`benchctl.campaign.yaml_io.LoadedYaml.where`); without it the message names
    the index. ``limits`` are LimitSpecs, or anything with a ``metric`` (``expect:`` entries).
    Paths are written like every other campaign field: ``limits[0].metric``.
    """
    bad = unknown_metrics(limits)
    if not bad:
        return
    allowed = ", ".join(METRICS)
    lines = []
    for i, name in bad:
        prefix = f"{where((section, i, 'metric'))}: " if where else ""
        lines.append(f"{prefix}{field_path((section, i, 'metric'))}: unknown metric {name!r}"
                     f"{renamed_hint(name)} (allowed: {allowed})")
    raise ConfigError("\n".join(lines))


def check(runs: Sequence[RunReport], limits: Sequence[LimitSpec]) -> list[LimitFailure]:
    """Every (run, limit) pair that fails, in run order. Only analysed runs are checked.

    A metric the run has no value for (e.g. ``peak_spacing`` when no comb was found) fails
    the limit: a limit asks for evidence.
    """
    failures = []
    for run in runs:
        if not run.ok:
            continue
        for lim in limits:
            if lim.axis is not None and run.settings.get("axis") != lim.axis:
                continue
            raw = run.metrics.get(lim.metric)
            value = None if raw is None else float(raw)
            bad = value is None or math.isnan(value)
            if not bad and lim.max is not None and value > lim.max:  # type: ignore[operator]
                bad = True
            if not bad and lim.min is not None and value < lim.min:  # type: ignore[operator]
                bad = True
            if bad:
                failures.append(LimitFailure(run.run_id, run.index, lim.metric, value, lim))
    return failures
