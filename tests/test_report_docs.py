"""docs/report.md lists exactly the report's metric names with their units."""

from __future__ import annotations

import re
from pathlib import Path

from benchctl.report.metrics import METRICS

DOC = Path(__file__).resolve().parents[1] / "docs" / "report.md"
DOCS = DOC.parent


def test_metrics_table_matches_registry() -> None:
    """Name, unit, meaning and how its uncertainty is stated, per metric."""
    text = DOC.read_text(encoding="utf-8")
    block = text.split("<!-- metrics-table")[1].split("<!-- /metrics-table -->")[0]
    rows = re.findall(r"^\| `([a-z0-9_]+)` \| (.*) \|$", block, flags=re.M)
    assert [r[0] for r in rows] == list(METRICS)
    for name, rest in rows:
        cells = [c.replace("\\|", "|").strip() for c in re.split(r"(?<!\\)\|", rest)]
        m = METRICS[name]
        assert cells == [m.unit, m.description, m.uncertainty], name
        assert m.uncertainty, f"{name}: the registry must say how its uncertainty is stated"


def test_settings_table_matches_the_analysis_model() -> None:
    from benchctl.analysis import AnalysisSettings

    text = DOC.read_text(encoding="utf-8")
    block = text.split("<!-- settings-table")[1].split("<!-- /settings-table -->")[0]
    keys = re.findall(r"^\| `([a-z0-9_]+)` \| `([^`]*)` \|", block, flags=re.M)
    assert [k for k, _ in keys] == list(AnalysisSettings.model_fields)
    for key, default in keys:
        d = AnalysisSettings.model_fields[key].default
        shown = ("[" + ", ".join(map(str, d)) + "]" if isinstance(d, tuple)
                 else "null" if d is None else str(d))
        assert default == shown, key


def test_limit_examples_in_the_docs_use_report_metric_names() -> None:
    found = [
        (path.name, name)
        for path in sorted(DOCS.glob("*.md"))
        for name in re.findall(r"\{metric: ([A-Za-z0-9_]+)", path.read_text(encoding="utf-8"))
    ]
    assert {f for f, _ in found} >= {"campaigns.md", "report.md"}
    assert [(f, n) for f, n in found if n not in METRICS] == []
