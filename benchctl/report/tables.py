"""Results -> tables: the one place that decides which columns a report has and their units.

Used by every renderer (HTML, CSV, terminal) so the three always show the same numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from benchctl.report.metrics import METRICS, stated_uncertainty
from benchctl.report.model import CampaignReport, RunReport, Uncertainty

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


@dataclass(frozen=True)
class Measured:
    """A metric cell: its value (None: only bounded) and how well it is known."""

    value: float | int | None
    uncertainty: Uncertainty | None = None
    integer: bool = False

    def text(self, compact: bool = False) -> str:
        """:func:`measured_text` of the cell."""
        return measured_text(self.value, self.uncertainty, self.integer, compact)


#: uncertainty kind -> the summary.csv columns it fills (suffixes of the metric name)
CSV_PARTS: dict[str, tuple[str, ...]] = {
    "stderr": ("stderr",), "interval": ("low", "high"), "bound": ("low", "high"),
    "range": ("low", "high"), "upper_bound": ("upper_bound",),
}
#: how the table cells write an uncertainty (terminal legend, page note)
LEGEND = ("± s: 1σ standard error; v (a…b): the metric's interval (68.3 % unless "
          "docs/report.md says otherwise), bound or range; ≤ b: upper bound of a fit term the "
          "data do not support")


def metric_names_present(runs: list[RunReport]) -> list[str]:
    """Registry metric names that at least one run has a value (or an upper bound) for, in
    registry order."""
    have = {k for r in runs for k, v in r.metrics.items() if v is not None}
    have |= {k for r in runs for k in r.uncertainty}
    return [name for name in METRICS if name in have]


def uncertainty_parts(runs: list[RunReport], name: str) -> list[str]:
    """The summary.csv uncertainty columns of metric ``name`` that some run fills
    (``stderr``, ``low``, ``high``, ``upper_bound``), in that order."""
    kinds = {r.uncertainty[name].kind for r in runs if name in r.uncertainty}
    parts = {p for k in kinds for p in CSV_PARTS.get(k, ())}
    return [p for p in ("stderr", "low", "high", "upper_bound") if p in parts]


def _part(u: Uncertainty | None, part: str) -> float | None:
    if u is None or part not in CSV_PARTS.get(u.kind, ()):
        return None
    return getattr(u, part)


def summary_table(report: CampaignReport, split: bool = False) -> Table:
    """One row per run: identity, settings, status and every metric (with units).

    ``split`` (summary.csv): each metric a plain value, its uncertainty in columns of its own
    (``<metric>_stderr``, ``_low``, ``_high``, ``_upper_bound``: those some run has); else
    (screens) each metric cell a :class:`Measured`."""
    cols = [Column("index", "index"), Column("run_id", "run_id"), Column("status", "status")]
    cols += [Column(f"set.{key}", name, unit) for key, name, unit in SETTING_COLUMNS]
    names = metric_names_present(report.runs)
    parts = {n: uncertainty_parts(report.runs, n) for n in names} if split else {}
    for n in names:
        cols.append(Column(n, n, METRICS[n].unit))
        cols += [Column(f"{n}.{p}", f"{n}_{p}", METRICS[n].unit) for p in parts.get(n, ())]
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
            v, u = run.metrics.get(n), run.uncertainty.get(n)
            if split:
                row[n] = v
                row.update({f"{n}.{p}": _part(u, p) for p in parts[n]})
            else:
                row[n] = Measured(v, u, METRICS[n].integer) if v is not None or u else None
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
    """Metric / value (with its uncertainty: :func:`measured_text`) / what the uncertainty is
    / unit / caveat / meaning rows of one run (metrics with a value or an upper bound);
    ``caveat``: the numbers of the run's notes that qualify the metric."""
    cols = [Column("metric", "metric"), Column("value", "value"),
            Column("uncertainty", "uncertainty"), Column("unit", "unit"),
            Column("caveat", "caveat"), Column("meaning", "meaning")]
    rows = []
    for n, m in METRICS.items():
        v, u = run.metrics.get(n), run.uncertainty.get(n)
        if v is None and u is None:
            continue
        notes = [run.notes.index(t) + 1 for t in run.caveats.get(n, ()) if t in run.notes]
        rows.append({"metric": n, "value": Measured(v, u, m.integer),
                     "uncertainty": uncertainty_kind(u) if u else stated_uncertainty(n),
                     "unit": m.unit, "caveat": ", ".join(f"note {k}" for k in notes),
                     "meaning": m.description})
    return Table(cols, rows)


#: Columns of the expectations table (measured vs expected, in each row's unit).
EXPECT_COLUMNS: tuple[Column, ...] = (
    Column("index", "index"), Column("run_id", "run_id"), Column("metric", "metric"),
    Column("unit", "unit"), Column("expected", "expected"), Column("measured", "measured"),
    Column("difference", "difference"), Column("difference_pct", "difference", "%"),
    Column("tolerance", "tolerance ±"), Column("verdict", "verdict"),
)


def expectations_table(report: CampaignReport) -> Table:
    """One row per (expectation, matching run): measured (a :class:`Measured`, with its
    uncertainty) vs expected, difference, verdict."""
    rows = [{"index": e.index, "run_id": e.run_id, "metric": e.metric, "unit": e.unit,
             "expected": e.expected,
             "measured": None if e.measured is None else Measured(e.measured,
                                                                  e.measured_uncertainty),
             "difference": e.difference,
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


def plus_minus(value: float, err: float) -> str:
    """``value ± err``: err to 2 significant digits, value to the same decimal place."""
    if not (math.isfinite(value) and math.isfinite(err)) or err <= 0:
        return f"{fmt(value)} ± {fmt(err)}"
    dec = max(0, 1 - math.floor(math.log10(err)))
    return f"{value:.{dec}f} ± {err:.{dec}f}"


def measured_text(value: float | int | None, u: Uncertainty | None, integer: bool = False,
                  compact: bool = False) -> str:
    """A value with its uncertainty: ``v ± s`` (1σ standard error), ``v (a…b)`` (an interval
    or a bound), ``≤ b`` (an upper bound only); ``compact``: without spaces."""
    if value is None:
        if u is not None and u.kind == "upper_bound" and u.upper_bound is not None:
            text = f"≤ {fmt(u.upper_bound)}"
        else:
            return ""
    elif u is None:
        return fmt(value, integer)
    elif u.kind == "stderr" and u.stderr is not None:
        text = plus_minus(float(value), u.stderr)
    elif u.low is not None and u.high is not None:
        text = f"{fmt(value, integer)} ({fmt(u.low)}…{fmt(u.high)})"
    else:
        return fmt(value, integer)
    return text.replace(" ", "") if compact else text


def uncertainty_kind(u: Uncertainty) -> str:
    """What the uncertainty shown with a value is: ``1σ standard error``, ``68.3 % interval
    (3400 dof)``, ``bound``, ``range``, ``upper bound: the data do not support the term``."""
    if u.kind == "stderr":
        return "1σ standard error"
    if u.kind == "upper_bound":
        return "upper bound: the data do not support the term"
    if u.kind == "interval":
        dof = "" if u.dof is None else f" ({fmt(float(u.dof))} dof)"
        return f"{100 * (u.confidence or 0.683):.1f} % interval{dof}"
    return u.kind


def uncertainty_text(u: Uncertainty) -> str:
    """What the uncertainty is, in words: ``± 0.00031 (1σ standard error)``, ``68.3 %
    interval 289.1…294, 3400 dof``, ``bound 85.2…97.3``, ``upper bound 12.3 (the data do not
    support the term)``."""
    if u.kind == "stderr" and u.stderr is not None:
        return f"± {fmt(u.stderr)} (1σ standard error)"
    if u.kind == "upper_bound" and u.upper_bound is not None:
        return f"upper bound {fmt(u.upper_bound)} (the data do not support the term)"
    if u.low is None or u.high is None:
        return ""
    if u.kind in ("bound", "range"):
        return f"{u.kind} {fmt(u.low)}…{fmt(u.high)}"
    dof = "" if u.dof is None else f", {fmt(float(u.dof))} dof"
    return f"{100 * (u.confidence or 0.683):.1f} % interval {fmt(u.low)}…{fmt(u.high)}{dof}"


def cell_text(col: Column, value: Any, compact: bool = False) -> str:
    """Format a cell knowing its column (integer metrics print without decimals; a
    :class:`Measured` with its uncertainty)."""
    if isinstance(value, Measured):
        return value.text(compact)
    m = METRICS.get(col.key)
    return fmt(value, integer=bool(m and m.integer))


def selection_text(selection: dict[str, Any], shown: int, total: int) -> str:
    """``--only 3,5 -k usart_baud=104000: 2 of 9 runs`` (the page's meta line)."""
    return f"{selection.get('text', '')}: {shown} of {total} runs"


def _distinct_text(values: list[dict[str, Any]], total: int) -> str:
    """One value (held by every run) as is; several as ``a (3 runs); b (2 runs)``."""
    def text(v: Any) -> str:
        return "not given" if v is None else str(v)

    if len(values) == 1 and values[0]["runs"] == total:
        return text(values[0]["value"])
    return "; ".join(f"{text(v['value'])} ({v['runs']} run{'s' * (v['runs'] != 1)})"
                     for v in values)


def provenance_table(report: CampaignReport) -> Table:
    """Where the data came from (report.provenance) as ``item``/``value`` rows: bench, data
    source, firmware, capture times, campaign file and hash, software and hosts of capture and
    report, then one row per metadata key."""
    p = report.provenance
    n = int(p.get("runs", 0))
    soft = p.get("report_software", {})
    commit = soft.get("commit")
    rows: list[tuple[str, str]] = [
        ("bench", _distinct_text(p.get("benches", []), n)),
        ("data from", _distinct_text(p.get("kinds", []), n)),
        ("firmware (*IDN?)", _distinct_text(p.get("firmware", []), n)),
        ("capture start (UTC)", str(p.get("capture_start_utc") or "not recorded")),
        ("capture end (UTC)", str(p.get("capture_end_utc") or "not recorded")),
        ("campaign file", _distinct_text(p.get("campaign_file", []), n)),
        ("campaign SHA-256", _distinct_text(p.get("campaign_sha256", []), n)),
        ("captured with", _distinct_text(p.get("capture_software", []), n)),
        ("capture host", _distinct_text(p.get("capture_host", []), n)),
        ("report by", f"benchctl {soft.get('benchctl', 'unknown')}"
                      + (f" (commit {commit})" if commit else " (git commit not available)")),
        ("report host", str(p.get("report_host", "unknown"))),
    ]
    rows += [(f"metadata: {k}", _distinct_text(v, n)) for k, v in p.get("metadata", {}).items()]
    return Table([Column("item", "item"), Column("value", "value")],
                 [{"item": a, "value": b} for a, b in rows])


def settings_table(report: CampaignReport) -> Table:
    """The analysis settings used: ``setting``, ``value`` (JSON text for lists and mappings)
    and ``from`` (``campaign``, ``--set``, ``--filter`` or ``default``)."""
    import json

    source = report.provenance.get("analysis_settings_source", {})
    rows = []
    for key in sorted(report.analysis_settings):
        value = report.analysis_settings[key]
        text = value if isinstance(value, str) else json.dumps(value, ensure_ascii=False)
        rows.append({"setting": key, "value": text, "from": source.get(key, "")})
    return Table([Column("setting", "setting"), Column("value", "value"),
                  Column("from", "from")], rows)


def swept_parameters(runs: list[RunReport]) -> list[str]:
    """Run settings that take more than one value across the runs (excluding repeat)."""
    keys: dict[str, set[Any]] = {}
    for r in runs:
        for k, v in r.settings.items():
            if k not in ("repeat", "capture") and isinstance(v, int | float | str):
                keys.setdefault(k, set()).add(v)
    return [k for k in ("odr_hz", "usart_baud", "spi_hz", "axis", "read_mode", "pacing",
                        "range_g", "full_res") if len(keys.get(k, ())) > 1]


def sweep_param(runs: list[RunReport]) -> str | None:
    """The setting campaign figures key runs to: ``usart_baud`` when swept, else the first
    swept setting (None: nothing is swept)."""
    swept = swept_parameters(runs)
    return "usart_baud" if "usart_baud" in swept else (swept[0] if swept else None)
