"""report.json and summary.csv writers (atomic: temp file + os.replace)."""

from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from benchctl.report.build import summary_table
from benchctl.report.metrics import METRICS
from benchctl.report.model import CampaignReport, RunReport

REPORT_JSON_SCHEMA = 1


def _clean(value: Any) -> Any:
    """JSON-safe value: numpy scalars to Python, NaN/inf to None."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return [_clean(v) for v in value.tolist()]
    return value


def run_to_json(run: RunReport) -> dict[str, Any]:
    """One run as report.json holds it: identity, settings, every metric with its unit."""
    return _clean({
        "run_id": run.run_id,
        "index": run.index,
        "file": run.path,
        "status": run.status,
        "error": run.error,
        "settings": run.settings,
        "raw_check": run.raw_check,
        "raw_matches_stored": run.raw_matches,
        "metrics": {
            name: {"value": run.metrics[name], "unit": METRICS[name].unit}
            for name in METRICS
            if name in run.metrics
        },
        "peaks_hz": list(run.peaks_hz),
        "fit_terms": [{"name": t.name, "value": t.value, "unit": t.unit} for t in run.fit_terms],
        "analysis_settings": run.analysis_settings,
    })


def report_to_json(report: CampaignReport) -> dict[str, Any]:
    """The whole report.json document."""
    return _clean({
        "schema": REPORT_JSON_SCHEMA,
        "generated_utc": report.generated_utc,
        "results_dir": report.results_dir,
        "campaign": report.campaign_name,
        "campaign_file": report.campaign_path,
        "versions": report.versions,
        "analysis_settings": report.analysis_settings,
        "metric_units": {m.name: m.unit for m in METRICS.values()},
        "runs": [run_to_json(r) for r in report.runs],
    })


def _atomic_write(path: Path, text: str) -> Path:
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", encoding="utf-8", newline="") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    return path


def write_json(report: CampaignReport, path: Path) -> Path:
    """Write report.json (UTF-8, indented)."""
    return _atomic_write(path, json.dumps(report_to_json(report), indent=2, ensure_ascii=False))


def summary_csv_text(report: CampaignReport) -> str:
    """summary.csv: one row per run, units in the column names, full float precision."""
    table = summary_table(report)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow([c.title for c in table.columns])
    for row in table.rows:
        cells = []
        for c in table.columns:
            v = _clean(row.get(c.key))
            cells.append("" if v is None else (repr(v) if isinstance(v, float) else v))
        writer.writerow(cells)
    return buf.getvalue()


def write_csv(report: CampaignReport, path: Path) -> Path:
    """Write summary.csv."""
    return _atomic_write(path, summary_csv_text(report))
