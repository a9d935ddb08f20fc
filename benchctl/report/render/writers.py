"""report.json and summary.csv writers (written atomically by :mod:`benchctl.report.files`)."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from benchctl.report.files import atomic_write_text
from benchctl.report.metrics import METRICS
from benchctl.report.model import CampaignReport, ExpectationResult, RunReport, Uncertainty
from benchctl.report.tables import summary_table

#: 2: metrics carry their uncertainty (stderr / low, high, confidence / upper_bound,
#: supported) and caveats; fit_terms plain names with supported/low/high/upper_bound;
#: campaign-level notes; metric renames (docs/report.md, *report.json schema*)
REPORT_JSON_SCHEMA = 2


def json_clean(value: Any) -> Any:
    """JSON-safe value: numpy scalars to Python, NaN/inf to None."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): json_clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return [json_clean(v) for v in value.tolist()]
    return value


def _adev_table(run: RunReport) -> dict[str, Any] | None:
    """The run's Allan deviation table (τ s; ADEV and CI in g; EDF; α) for report.json."""
    c = run.curves.get("adev")
    if c is None:
        return None
    cols = ("tau_s", "adev_g", "ci_low_g", "ci_high_g", "edf", "alpha")
    return {"units": {k: c.units[k] for k in cols if k in c.units},
            "confidence": c.attrs.get("confidence"),
            **{k: c.columns[k] for k in cols if k in c.columns}}


def uncertainty_json(u: Uncertainty) -> dict[str, Any]:
    """The fields of one uncertainty a report.json metric carries (None fields left out):
    ``uncertainty`` (its kind), ``stderr`` or ``low``/``high`` (+ ``confidence``, ``dof``) or
    ``upper_bound``, and ``supported`` for fit terms."""
    out: dict[str, Any] = {"uncertainty": u.kind}
    for key in ("stderr", "low", "high", "confidence", "dof", "upper_bound", "supported"):
        v = getattr(u, key)
        if v is not None:
            out[key] = v
    return out


def metric_json(run: RunReport, name: str) -> dict[str, Any]:
    """``{value, unit}`` plus the metric's uncertainty and ``caveats`` (notes qualifying it)."""
    entry: dict[str, Any] = {"value": run.metrics.get(name), "unit": METRICS[name].unit}
    u = run.uncertainty.get(name)
    if u is not None:
        entry.update(uncertainty_json(u))
    if run.caveats.get(name):
        entry["caveats"] = list(run.caveats[name])
    return entry


def run_to_json(run: RunReport) -> dict[str, Any]:
    """One run as report.json holds it: identity, settings, every metric with its unit."""
    return json_clean({
        "run_id": run.run_id,
        "index": run.index,
        "file": run.path,
        "status": run.status,
        "error": run.error,
        "settings": run.settings,
        "metadata": run.metadata,
        "raw_check": run.raw_check,
        "raw_matches_stored": run.raw_matches,
        "metrics": {name: metric_json(run, name) for name in METRICS
                    if name in run.metrics or name in run.uncertainty},
        "peaks_hz": list(run.peaks_hz),
        "notes": list(run.notes),
        "fit_terms": [{"name": t.name, "value": t.value, "unit": t.unit,
                       "supported": t.supported, "low": t.low, "high": t.high,
                       "upper_bound": t.upper_bound} for t in run.fit_terms],
        "filters": run.filters,
        "adev": _adev_table(run),
        "analysis_settings": run.analysis_settings,
    })


def expectation_json(res: ExpectationResult) -> dict[str, Any]:
    """One report.json ``expectations`` entry (``measured_uncertainty``: the run's
    uncertainty of the metric as in its metrics entry, None without one)."""
    u = res.measured_uncertainty
    return {"index": res.index, "run_id": res.run_id, "metric": res.metric, "unit": res.unit,
            "expected": res.expected, "measured": res.measured,
            "measured_uncertainty": None if u is None else uncertainty_json(u),
            "difference": res.difference,
            "difference_pct": res.difference_pct, "tolerance": res.tolerance,
            "tolerance_pct": res.tolerance_pct, "ok": res.ok, "expect_index": res.position}


def report_to_json(report: CampaignReport) -> dict[str, Any]:
    """The whole report.json document."""
    return json_clean({
        "schema": REPORT_JSON_SCHEMA,
        "generated_utc": report.generated_utc,
        "results_dir": report.results_dir,
        "campaign": report.campaign_name,
        "campaign_file": report.campaign_path,
        "versions": report.versions,
        "analysis_settings": report.analysis_settings,
        "selection": report.selection,  # --only/-k and how many runs it kept; null: all runs
        "variant": report.variant,  # what a report with options is a variant of; null: none
        "provenance": report.provenance,
        "metric_units": {m.name: m.unit for m in METRICS.values()},
        "notes": list(report.notes),  # about the campaign: provenance, notes of every run
        "runs": [run_to_json(r) for r in report.runs],
        "expectations": [expectation_json(e) for e in report.expectations],
        "filters_campaign": report.filters_campaign,
        # the report-level key and the SHA-256 of the files written with this one: a later
        # report with the same key re-uses them (docs/report.md, *Result cache*)
        "cache_key": report.cache_key,
        "files_sha256": report.files_sha256,
    })


def report_json_text(report: CampaignReport) -> str:
    """report.json as text (UTF-8, indented)."""
    return json.dumps(report_to_json(report), indent=2, ensure_ascii=False)


def write_json(report: CampaignReport, path: Path) -> Path:
    """Write report.json (UTF-8, indented)."""
    return atomic_write_text(path, report_json_text(report))


def summary_csv_text(report: CampaignReport) -> str:
    """summary.csv: one row per run, units in the column names, full float precision; each
    metric's uncertainty in its own columns (``<metric>_stderr``, ``_low``, ``_high``,
    ``_upper_bound``)."""
    table = summary_table(report, split=True)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow([c.title for c in table.columns])
    for row in table.rows:
        cells = []
        for c in table.columns:
            v = json_clean(row.get(c.key))
            cells.append("" if v is None else (repr(v) if isinstance(v, float) else v))
        writer.writerow(cells)
    return buf.getvalue()


def write_csv(report: CampaignReport, path: Path) -> Path:
    """Write summary.csv."""
    return atomic_write_text(path, summary_csv_text(report))
