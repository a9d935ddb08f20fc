"""The report in the terminal: rich tables on a TTY, one line per run otherwise; then the
campaign's and the runs' notes."""

from __future__ import annotations

from typing import TextIO

from rich.console import Console
from rich.table import Table as RichTable

from benchctl.report.model import CampaignReport
from benchctl.report.tables import (
    LEGEND,
    Column,
    Measured,
    cell_text,
    expectations_table,
    provenance_table,
    summary_table,
)

#: Columns shown in the terminal (the rest are in summary.csv / report.json): on a terminal
#: as two tables (rates and combs, then noise), otherwise on one line per run.
RATE_KEYS = ("index", "run_id", "status", "set.odr_hz", "set.usart_baud", "set.axis",
             "repeats", "update_rate", "peak_spacing", "beat", "torn_reads", "sync_losses")
NOISE_KEYS = ("index", "run_id", "noise_density", "adev_min", "velocity_random_walk",
              "bias_instability", "acceleration_random_walk", "fit_chi2_per_dof",
              "fit_model_adequate")
TERMINAL_KEYS = (*RATE_KEYS, *(k for k in NOISE_KEYS if k not in RATE_KEYS))
LEFT = ("run_id", "status", "set.axis")


def _columns(report: CampaignReport, keys: tuple[str, ...]
             ) -> tuple[list[Column], list[dict[str, object]]]:
    table = summary_table(report)
    cols = [c for c in table.columns if c.key in keys]
    cols.sort(key=lambda c: keys.index(c.key))
    return cols, table.rows


def _rich_table(report: CampaignReport, keys: tuple[str, ...], title: str) -> RichTable:
    cols, rows = _columns(report, keys)
    rt = RichTable(title=title)
    for c in cols:
        rt.add_column(c.title, justify="left" if c.key in LEFT else "right")
    for row in rows:
        style = None if row["status"] == "complete" else "red"
        rt.add_row(*(cell_text(c, row.get(c.key)) for c in cols), style=style)
    return rt


def print_report(report: CampaignReport, stream: TextIO | None = None,
                 tty: bool | None = None) -> None:
    """Print the run summary (each number with its uncertainty), the campaign's notes and
    every run's notes; ``tty`` None: detect from the stream."""
    console = Console(file=stream, force_terminal=tty, highlight=False, soft_wrap=not tty)
    cols, rows = _columns(report, TERMINAL_KEYS)
    if console.is_terminal:
        console.print(_rich_table(report, RATE_KEYS, f"benchctl report: {report.campaign_name}"))
        if report.good_runs:
            console.print(_rich_table(report, NOISE_KEYS, "noise (IEEE 952 fit: N, B, K)"))
    else:
        for row in rows:
            parts = [f"{c.title}={cell_text(c, row.get(c.key), compact=True)}" for c in cols
                     if row.get(c.key) is not None]
            console.print(" ".join(parts), markup=False, highlight=False)
    if any(isinstance(v, Measured) and v.uncertainty for r in rows for v in r.values()):
        console.print(f"uncertainties: {LEGEND}", markup=False, highlight=False)
    for run in report.bad_runs:
        console.print(f"run {run.index} {run.run_id} {run.status}: {run.error}", markup=False,
                      highlight=False)
    print_provenance(report, console)
    print_notes(report, console)
    print_expectations(report, console)


#: provenance rows printed in the terminal (all are in report.html and report.json)
TERMINAL_PROVENANCE = ("bench", "data from", "firmware (*IDN?)", "capture start (UTC)",
                       "capture end (UTC)")


def print_provenance(report: CampaignReport, console: Console) -> None:
    """``provenance: bench …; data from …; …`` (one line), a warning line when some data come
    from software, and one ``metadata: key=value …`` line when the runs have metadata."""
    if not report.provenance:
        return
    rows = {r["item"]: r["value"] for r in provenance_table(report).rows}
    shown = "; ".join(f"{k} {rows[k]}" for k in TERMINAL_PROVENANCE if k in rows)
    console.print(f"provenance: {shown}", markup=False, highlight=False)
    if report.provenance.get("not_hardware_runs"):
        console.print("SIMULATED BENCH: these data do not come from sensor hardware",
                      markup=False, highlight=False)
    meta = [f"{k.removeprefix('metadata: ')}={v}" for k, v in rows.items()
            if k.startswith("metadata: ")]
    if meta:
        console.print("metadata: " + " ".join(meta), markup=False, highlight=False)


def print_notes(report: CampaignReport, console: Console) -> None:
    """``note: …`` per campaign note, then ``run <index> <run_id> note <k>: …`` per run note
    (caveats of a fit included: they qualify the numbers above)."""
    for note in report.notes:
        console.print(f"note: {note}", markup=False, highlight=False)
    for run in report.good_runs:
        for k, note in enumerate(run.notes, 1):
            console.print(f"run {run.index} {run.run_id} note {k}: {note}", markup=False,
                          highlight=False)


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
