"""The report in the terminal: a rich table on a TTY, one line per run otherwise."""

from __future__ import annotations

from typing import TextIO

from rich.console import Console
from rich.table import Table as RichTable

from benchctl.report.model import CampaignReport
from benchctl.report.tables import Column, cell_text, expectations_table, summary_table

#: Columns shown in the terminal (the rest are in summary.csv / report.json).
TERMINAL_KEYS = ("index", "run_id", "status", "set.odr_hz", "set.usart_baud", "set.axis",
                 "frames", "repeats", "update_rate", "peak_spacing", "beat", "predicted_beat",
                 "noise_density", "torn_reads", "sync_losses")


def _columns(report: CampaignReport) -> tuple[list[Column], list[dict[str, object]]]:
    table = summary_table(report)
    cols = [c for c in table.columns if c.key in TERMINAL_KEYS]
    cols.sort(key=lambda c: TERMINAL_KEYS.index(c.key))
    return cols, table.rows


def print_report(report: CampaignReport, stream: TextIO | None = None,
                 tty: bool | None = None) -> None:
    """Print the run summary; ``tty`` None: detect from the stream."""
    console = Console(file=stream, force_terminal=tty, highlight=False, soft_wrap=not tty)
    cols, rows = _columns(report)
    if console.is_terminal:
        rt = RichTable(title=f"benchctl report: {report.campaign_name}")
        for c in cols:
            rt.add_column(c.title, justify="left" if c.key in ("run_id", "status", "set.axis")
                          else "right")
        for row in rows:
            style = None if row["status"] == "complete" else "red"
            rt.add_row(*(cell_text(c, row.get(c.key)) for c in cols), style=style)
        console.print(rt)
    else:
        for row in rows:
            parts = [f"{c.title}={cell_text(c, row.get(c.key))}" for c in cols
                     if row.get(c.key) is not None]
            console.print(" ".join(parts), markup=False, highlight=False)
    for run in report.bad_runs:
        console.print(f"run {run.index} {run.run_id} {run.status}: {run.error}", markup=False,
                      highlight=False)
    print_expectations(report, console)


def print_expectations(report: CampaignReport, console: Console) -> None:
    """Measured vs expected per (expectation, run): a table on a TTY, else ``expect …`` lines."""
    if not report.expectations:
        return
    table = expectations_table(report)
    if console.is_terminal:
        rt = RichTable(title="expected values")
        for c in table.columns:
            rt.add_column(c.title, justify="left" if c.key in ("run_id", "metric", "unit",
                                                               "verdict") else "right")
        for row in table.rows:
            rt.add_row(*(cell_text(c, row.get(c.key)) for c in table.columns),
                       style=None if row["verdict"] == "ok" else "red")
        console.print(rt)
        return
    for row in table.rows:
        u = f" {row['unit']}" if row["unit"] else ""
        measured = "not computed" if row["measured"] is None else (
            f"{cell_text(table.columns[5], row['measured'])}{u}")
        diff = "" if row["difference"] is None else (
            f" difference={cell_text(table.columns[6], row['difference'])}{u}")
        pct = "" if row["difference_pct"] is None else (
            f" ({cell_text(table.columns[7], row['difference_pct'])} %)")
        console.print(f"expect run {row['index']} {row['run_id']}: {row['metric']} "
                      f"measured={measured} expected={cell_text(table.columns[4], row['expected'])}"
                      f"{u} ±{cell_text(table.columns[8], row['tolerance'])}{u}{diff}{pct} "
                      f"{row['verdict']}", markup=False, highlight=False)
