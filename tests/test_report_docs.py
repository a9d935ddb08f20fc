"""docs/report.md lists exactly the report's metric names with their units."""

from __future__ import annotations

import re
from pathlib import Path

from benchctl.report.metrics import METRICS

DOC = Path(__file__).resolve().parents[1] / "docs" / "report.md"


def test_metrics_table_matches_registry() -> None:
    text = DOC.read_text(encoding="utf-8")
    block = text.split("<!-- metrics-table")[1].split("<!-- /metrics-table -->")[0]
    rows = re.findall(r"^\| `([a-z0-9_]+)` \| ([^|]*) \| (.*) \|$", block, flags=re.M)
    assert [r[0] for r in rows] == list(METRICS)
    for name, unit, meaning in rows:
        assert unit.strip() == METRICS[name].unit, name
        assert meaning.replace("\\|", "|").strip() == METRICS[name].description, name
