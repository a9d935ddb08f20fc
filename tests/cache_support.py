"""What the result-cache tests share (tests/test_report_cache.py,
tests/test_report_current.py): a fixed report clock, a counter of the runs analysed, and the
small campaign (two complete runs, one failed) both work on."""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pytest
from test_report_fixtures import make_results_dir

from benchctl.report import service
from benchctl.report.compute import analyse

N = 40_000  # frames per complete run: enough for the noise fit
FIXED = datetime(2026, 12, 22, 12, 0, 0, tzinfo=UTC)


class _FixedClock:
    @staticmethod
    def now(tz: Any = None) -> datetime:
        return FIXED


def fix_clock(monkeypatch: pytest.MonkeyPatch) -> None:
    """Reports made from now on are generated at :data:`FIXED` (byte-identical files)."""
    monkeypatch.setattr(service, "datetime", _FixedClock)


def count_analyses(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The run ids analysed (appended by the wrapped analysis entry point)."""
    seen: list[str] = []
    real = analyse.analyse_run

    def counting(base: Any, *args: Any, **kw: Any) -> Any:
        seen.append(base.run_id)
        return real(base, *args, **kw)

    monkeypatch.setattr(analyse, "analyse_run", counting)
    return seen


def small_campaign(folder: Path) -> Path:
    """Two complete runs (one with 1 % torn reads) and a failed one, in ``folder``."""
    return make_results_dir(folder, [
        {"n_frames": N, "baud": 104000},
        {"n_frames": N, "baud": 105000, "seed": 1, "torn_fraction": 0.01},
        {"n_frames": 10, "status": "failed", "error": "device did not answer PING"},
    ])
