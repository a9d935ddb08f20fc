"""Every per-run figure of the report as inline SVG (kind -> SVG text).

Passed as ``render`` to :func:`benchctl.report.compute.batch.analyse_files`, so the figures are
drawn in the worker processes, in parallel, and the page only assembles them.
"""

from __future__ import annotations

from benchctl.report.model import RunReport
from benchctl.report.render.plots.filters import filter_svgs
from benchctl.report.render.plots.run import run_svgs


def run_figures(run: RunReport) -> dict[str, str]:
    """The run's figures and its filter figures."""
    return {**run_svgs(run), **filter_svgs(run)}
