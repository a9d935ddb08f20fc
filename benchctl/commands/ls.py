"""``benchctl ls [DIR] [--json]``: campaigns and their run directories, newest first.

Per run directory: the UTC stamp, the run counts (complete/failed/aborted/pending, from
summary.json, else the journal, else the run files) and report.html when it exists; then one
line per variant report (``reports/<id>/``) with its options and how many runs it covers. Thin: see
:mod:`benchctl.report.tools.listing`.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer


def register(app: typer.Typer) -> None:
    """Register ``ls``."""

    @app.command("ls")
    def ls_cmd(
        folder: Annotated[
            Path, typer.Argument(help="output root holding campaign folders (default: ./results)",
                           show_default=False)
        ] = Path("results"),
        as_json: Annotated[
            bool, typer.Option("--json", help="print a machine-readable JSON document")
        ] = False,
    ) -> None:
        """List campaigns, their run directories, run counts and reports."""
        from benchctl.report.tools.listing import list_results, listing_json

        campaigns = list_results(folder)
        if as_json:
            print(json.dumps(listing_json(campaigns), indent=2))
            return
        if not campaigns:
            print(f"{folder}: no campaign run directories")
            return
        for c in campaigns:
            print(f"{c.name}  ({len(c.run_dirs)} run directories, {c.path})")
            for d in c.run_dirs:
                counts = " ".join(f"{k} {v}" for k, v in d.counts.items())
                mark = " latest" if d.latest else ""
                page = f"report {d.report}" if d.report else "no report"
                print(f"  {d.stamp}{mark}  {d.status}: {counts} ({d.source})  {page}")
                for r in d.reports:
                    if r["variant"] is None and r["options"] is not None:
                        continue  # the default report: on the line above
                    what = ("options unknown (no readable report.json)" if r["options"] is None
                            else f"{r['options']}: {r['runs']} of {r['of']} runs")
                    print(f"    report {r['path']}  {what}")
        sys.stdout.flush()
