"""Results -> tables: the one place that decides which columns a report has and their units.

Used by every renderer (HTML, CSV, terminal) so the three always show the same numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from benchctl.report.metrics import METRICS
from benchctl.report.model import CampaignReport, RunReport

#: Run settings shown in tables: (RunSpec field, column name, unit).
SETTING_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("odr_hz", "odr", "Hz"),
    ("usart_baud", "usart_baud", "bit/s"),
    ("spi_hz", "spi_clock", "Hz"),
    ("axis", "axis", ""),
    ("read_mode", "read_mode", ""),
    ("pacing", "pacing", ""),
    ("frame_format", "frame_format", ""),
    ("repeat", "repeat", ""),
)


@dataclass(frozen=True)
class Column:
    """A table column: key into the row dict, display name, unit ("" when none)."""

    key: str
    name: str
    unit: str = ""

    @property
    def title(self) -> str:
        """``name [unit]`` (the CSV header and the table heading)."""
        return f"{self.name} [{self.unit}]" if self.unit else self.name


@dataclass
class Table:
    """Columns and rows of raw values (formatting is the renderer's job)."""

    columns: list[Column]
    rows: list[dict[str, Any]]


def metric_names_present(runs: list[RunReport]) -> list[str]:
    """Registry metric names that at least one run has a value for, in registry order."""
    have = {k for r in runs for k, v in r.metrics.items() if v is not None}
    return [name for name in METRICS if name in have]


def summary_table(report: CampaignReport) -> Table:
    """One row per run: identity, settings, status and every metric (with units)."""
    cols = [Column("index", "index"), Column("run_id", "run_id"), Column("status", "status")]
    cols += [Column(f"set.{key}", name, unit) for key, name, unit in SETTING_COLUMNS]
    names = metric_names_present(report.runs)
    cols += [Column(n, n, METRICS[n].unit) for n in names]
    # the campaign's expect: entries judged for each run: "ok" / "FAIL" (empty: not matched)
    judged: dict[tuple[int, str], str] = {}
    metric_of: dict[int, str] = {}
    for e in report.expectations:
        judged[(e.position, e.run_id)] = "ok" if e.ok else "FAIL"
        metric_of[e.position] = e.metric
    cols += [Column(f"expect.{i}", f"expect[{i}] {metric_of[i]}") for i in sorted(metric_of)]
    rows = []
    for run in report.runs:
        row: dict[str, Any] = {"index": run.index, "run_id": run.run_id, "status": run.status}
        for key, _, _ in SETTING_COLUMNS:
            row[f"set.{key}"] = run.settings.get(key)
        for n in names:
            row[n] = run.metrics.get(n)
        for i in metric_of:
            row[f"expect.{i}"] = judged.get((i, run.run_id))
        rows.append(row)
    return Table(cols, rows)


#: The summary's key columns, in this order (≤ 12): identity, the swept settings a reader
#: scans for, then the headline measurements. The full table is :func:`summary_table`.
KEY_COLUMNS: tuple[str, ...] = (
    "index", "status", "set.odr_hz", "set.usart_baud", "set.read_mode", "set.axis",
    "repeats", "update_rate", "beat", "peak_spacing", "noise_density", "adev_min",
)


def key_summary_table(report: CampaignReport) -> Table:
    """The summary with only :data:`KEY_COLUMNS` (those present), for screens."""
    full = summary_table(report)
    cols = [c for c in full.columns if c.key in KEY_COLUMNS]
    cols.sort(key=lambda c: KEY_COLUMNS.index(c.key))
    return Table(cols, full.rows)


def failures_table(report: CampaignReport) -> Table:
    """Failed, aborted and unreadable runs with their error text."""
    cols = [Column("index", "index"), Column("run_id", "run_id"), Column("status", "status"),
            Column("file", "file"), Column("error", "error")]
    rows = [{"index": r.index, "run_id": r.run_id,
             "status": "not analysed" if r.status == "complete" else r.status, "file": r.path,
             "error": r.error or ""} for r in report.bad_runs]
    return Table(cols, rows)


def run_metrics_table(run: RunReport) -> Table:
    """Metric / value / unit rows of one run (only metrics with a value)."""
    cols = [Column("metric", "metric"), Column("value", "value"), Column("unit", "unit"),
            Column("meaning", "meaning")]
    rows = [
        {"metric": n, "value": run.metrics[n], "unit": METRICS[n].unit,
         "meaning": METRICS[n].description}
        for n in METRICS
        if run.metrics.get(n) is not None
    ]
    return Table(cols, rows)


#: Columns of the expectations table (measured vs expected, in each row's unit).
EXPECT_COLUMNS: tuple[Column, ...] = (
    Column("index", "index"), Column("run_id", "run_id"), Column("metric", "metric"),
    Column("unit", "unit"), Column("expected", "expected"), Column("measured", "measured"),
    Column("difference", "difference"), Column("difference_pct", "difference", "%"),
    Column("tolerance", "tolerance ±"), Column("verdict", "verdict"),
)


def expectations_table(report: CampaignReport) -> Table:
    """One row per (expectation, matching run): measured vs expected, difference, verdict."""
    rows = [{"index": e.index, "run_id": e.run_id, "metric": e.metric, "unit": e.unit,
             "expected": e.expected, "measured": e.measured, "difference": e.difference,
             "difference_pct": e.difference_pct, "tolerance": e.tolerance,
             "verdict": "ok" if e.ok else "FAIL"} for e in report.expectations]
    return Table(list(EXPECT_COLUMNS), rows)


def fmt(value: Any, integer: bool = False) -> str:
    """Human text of one cell: 4 significant digits for floats, '' for None."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if integer and value.is_integer():
            return str(int(value))
        if value != 0 and (abs(value) >= 1e6 or abs(value) < 1e-3):
            return f"{value:.4g}"
        return f"{value:.4g}" if abs(value) < 1e4 else f"{value:.0f}"
    return str(value)


def cell_text(col: Column, value: Any) -> str:
    """Format a cell knowing its column (integer metrics print without decimals)."""
    m = METRICS.get(col.key)
    return fmt(value, integer=bool(m and m.integer))


def selection_text(selection: dict[str, Any], shown: int, total: int) -> str:
    """``--only 3,5 -k usart_baud=104000: 2 of 9 runs`` (the page's meta line)."""
    return f"{selection.get('text', '')}: {shown} of {total} runs"
