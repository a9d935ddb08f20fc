"""``benchctl.open_report``: a report's report.json as a pandas DataFrame, one row a run.

The columns are summary.csv's (docs/report.md), named as there without the ``[unit]``
suffix: ``index``, ``status``, the settings (``odr``, ``usart_baud``, ``spi_clock``, ``axis``,
``read_mode``, ``pacing``, ``frame_format``, ``repeat``), then per metric its value and its
uncertainty columns (``<metric>_stderr``, ``_low``, ``_high``, ``_upper_bound``: those some
run fills), then ``expect[i] <metric>``; the other scalar settings of the runs follow
(``range_g``, ``full_res``, ``capture_frames``, …). Units, what each uncertainty is, the
swept settings, notes and caveats are in ``DataFrame.attrs`` (docs/api.md).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from benchctl.errors import ConfigError
from benchctl.report.metrics import METRICS
from benchctl.report.tables import CSV_PARTS, SETTING_COLUMNS

if TYPE_CHECKING:
    import pandas

#: the report.json schema this reader knows (benchctl.report.render.writers)
SCHEMA = 2
REPORT_FILE = "report.json"
PARTS = ("stderr", "low", "high", "upper_bound")


def _load(path: str | os.PathLike[str]) -> tuple[Path, dict[str, Any]]:
    p = Path(path)
    if p.is_dir():
        p = p / REPORT_FILE
    if not p.is_file():
        raise ConfigError(f"{p}: no report.json (run `benchctl report` on the results "
                          "directory first)")
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{p}: not a readable report.json ({exc})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("runs"), list):
        raise ConfigError(f"{p}: not a benchctl report.json (no runs list)")
    if doc.get("schema") != SCHEMA:
        raise ConfigError(f"{p}: schema {doc.get('schema')!r} is not supported (allowed: "
                          f"{SCHEMA}; write it again with `benchctl report`)")
    return p, doc


def _metric_names(runs: list[dict[str, Any]]) -> list[str]:
    """Metrics some run has a value or an uncertainty of: registry order, then unknown ones
    (a newer report) in order of appearance — as summary.csv picks them."""
    have: list[str] = []
    for r in runs:
        for name, m in (r.get("metrics") or {}).items():
            if name not in have and (m.get("value") is not None or "uncertainty" in m):
                have.append(name)
    return [n for n in METRICS if n in have] + [n for n in have if n not in METRICS]


def _parts(runs: list[dict[str, Any]], name: str) -> list[str]:
    kinds = {r["metrics"][name].get("uncertainty") for r in runs
             if name in (r.get("metrics") or {})}
    used = {p for k in kinds if k for p in CSV_PARTS.get(k, ())}
    return [p for p in PARTS if p in used]


def _settings(run: dict[str, Any]) -> dict[str, Any]:
    """Scalar settings of a run: summary.csv's columns first, then the rest by key."""
    s = run.get("settings") or {}
    out = {col: s.get(key) for key, col, _ in SETTING_COLUMNS}
    named = {key for key, _, _ in SETTING_COLUMNS}
    for key, value in s.items():
        if key in named:
            continue
        if isinstance(value, dict):
            out.update({f"{key}_{k}": v for k, v in value.items()
                        if not isinstance(v, dict | list)})
        elif not isinstance(value, list):
            out[key] = value
    return out


def open_report(path: str | os.PathLike[str]) -> pandas.DataFrame:
    """report.json of a report directory (or the file) as a DataFrame indexed by run id.

    ``attrs``: ``units`` (column -> unit, "" for none), ``uncertainty`` (metric -> what its
    uncertainty columns are, docs/report.md), ``swept`` (setting columns whose values differ
    between runs), ``notes`` (the campaign's notes), ``run_notes`` (run id -> its notes),
    ``caveats`` (run id -> metric -> the notes that qualify it), ``campaign``,
    ``results_dir``, ``analysis_settings``, ``selection``, ``file``.
    Raises :class:`benchctl.errors.ConfigError` (one line) for a missing or foreign file.
    """
    import pandas as pd

    p, doc = _load(path)
    runs = [r for r in doc["runs"] if isinstance(r, dict)]
    names = _metric_names(runs)
    parts = {n: _parts(runs, n) for n in names}
    units: dict[str, str] = {"index": "", "status": ""}
    units.update({col: unit for _, col, unit in SETTING_COLUMNS})
    for n in names:
        unit = METRICS[n].unit if n in METRICS else (doc.get("metric_units") or {}).get(n, "")
        units.update({n: unit, **{f"{n}_{q}": unit for q in parts[n]}})
    expect = {e["expect_index"]: e["metric"] for e in doc.get("expectations") or []}
    judged = {(e["expect_index"], e["run_id"]): "ok" if e["ok"] else "FAIL"
              for e in doc.get("expectations") or []}
    rows = []
    setting_cols = [col for _, col, _ in SETTING_COLUMNS]
    for r in runs:
        row: dict[str, Any] = {"run_id": r.get("run_id"), "index": r.get("index"),
                               "status": r.get("status")}
        settings = _settings(r)
        row.update({col: settings.pop(col) for _, col, _ in SETTING_COLUMNS})
        metrics = r.get("metrics") or {}
        for n in names:
            m = metrics.get(n) or {}
            row[n] = m.get("value")
            kind_parts = CSV_PARTS.get(m.get("uncertainty") or "", ())
            row.update({f"{n}_{q}": m.get(q) if q in kind_parts else None for q in parts[n]})
        row.update({f"expect[{i}] {expect[i]}": judged.get((i, r.get("run_id")))
                    for i in sorted(expect)})
        for k, v in settings.items():
            if k not in row:
                row[k] = v
                if k not in setting_cols:
                    setting_cols.append(k)
        rows.append(row)
    df = pd.DataFrame(rows).set_index("run_id") if rows else pd.DataFrame(
        columns=["run_id"]).set_index("run_id")
    df.attrs.update({
        "units": {c: units.get(c, "") for c in df.columns},
        "uncertainty": {n: METRICS[n].uncertainty for n in names if n in METRICS},
        "swept": [c for c in setting_cols
                  if c in df.columns and df[c].astype(str).nunique(dropna=False) > 1],
        "notes": list(doc.get("notes") or []),
        "run_notes": {r.get("run_id"): list(r.get("notes") or []) for r in runs},
        "caveats": {r.get("run_id"): {n: list(m["caveats"]) for n, m in
                                      (r.get("metrics") or {}).items() if m.get("caveats")}
                    for r in runs},
        "campaign": doc.get("campaign"), "results_dir": doc.get("results_dir"),
        "analysis_settings": doc.get("analysis_settings"), "selection": doc.get("selection"),
        "file": str(p),
    })
    return df
