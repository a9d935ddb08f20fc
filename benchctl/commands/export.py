"""``benchctl export RUN.h5|RESULTS_DIR``: curves, samples and metrics as CSV/NPZ/netCDF
(+ Kalibr).

A run file is analysed like ``benchctl analyze`` does; a results directory like ``benchctl
report`` does (every run, in parallel). Thin: see :mod:`benchctl.report.tools.export`.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from benchctl.commands.options import NoCacheOption
from benchctl.errors import EXIT_RUNS_FAILED, ConfigError


def register(app: typer.Typer) -> None:
    """Register ``export`` on the app."""

    @app.command("export")
    def export_cmd(
        source: Annotated[Path, typer.Argument(help="a run file (.h5) or a results directory")],
        what: Annotated[
            list[str] | None,
            typer.Option("--what", help="adev, psd, samples, metrics (repeat; default: adev, "
                         "psd, metrics)"),
        ] = None,
        fmt: Annotated[str, typer.Option("--format", help="csv, npz or netcdf")] = "csv",
        out: Annotated[
            Path | None, typer.Option("--out", help="output directory (default: ./export)")
        ] = None,
        kalibr: Annotated[
            bool, typer.Option("--kalibr", help="also write a Kalibr imu.yaml per run")
        ] = False,
        jobs: Annotated[
            int | None, typer.Option("--jobs", "-j", min=1, help="worker processes "
                                     "(results directory; default: number of CPUs)")
        ] = None,
        no_cache: NoCacheOption = False,
    ) -> None:
        """Write a run's (or a campaign's) curves, samples and metrics for other tools."""
        from benchctl.report.service import build_report
        from benchctl.report.tools.analyze_run import analyse_run_file
        from benchctl.report.tools.export import export_runs

        if not source.exists():
            raise ConfigError(f"{source}: not found (expected a run file or results directory)")
        if source.is_file():
            runs = [analyse_run_file(source)]
        else:
            runs = build_report(source, jobs=jobs, use_cache=not no_cache)[0].runs
        paths = export_runs(runs, out or Path("export"), what or ["adev", "psd", "metrics"],
                            fmt, kalibr)
        for p in paths:
            print(p)
        bad = [r for r in runs if not r.ok]
        for r in bad:
            print(f"benchctl: run {r.index} {r.run_id} not exported: {r.status}"
                  f"{': ' + r.error if r.error else ''}", file=sys.stderr)
        if bad:
            sys.exit(EXIT_RUNS_FAILED)
