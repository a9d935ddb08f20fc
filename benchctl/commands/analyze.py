"""``benchctl analyze RUN.h5`` / ``benchctl analyze FILE.csv --rate HZ --column NAME --unit g|LSB``.

One recording, analysed like one run of ``benchctl report`` (run files: from the raw bytes,
with the analysis settings of the campaign stored in the file); the metrics are printed as a
table (``--json``: the run's report.json entry on stdout). Thin: see :mod:`benchctl.report`.
"""

from __future__ import annotations

import json
import sys
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from benchctl.errors import EXIT_RUNS_FAILED, ConfigError


class Unit(StrEnum):
    """Unit of a CSV column."""

    g = "g"
    LSB = "LSB"


def register(app: typer.Typer) -> None:
    """Register ``analyze`` on the app."""

    @app.command("analyze")
    def analyze_cmd(
        path: Annotated[Path, typer.Argument(help="a run file (.h5) or a CSV recording (.csv)")],
        rate: Annotated[
            float | None, typer.Option("--rate", help="CSV: sample rate, Hz")
        ] = None,
        column: Annotated[str | None, typer.Option("--column", help="CSV: column name")] = None,
        unit: Annotated[Unit | None, typer.Option("--unit", help="CSV: unit of the column")] = None,
        lsb_per_g: Annotated[
            float | None,
            typer.Option("--lsb-per-g", help="CSV with --unit LSB: scale, LSB/g (default 256)"),
        ] = None,
        as_json: Annotated[
            bool, typer.Option("--json", help="print JSON instead of a table")
        ] = False,
    ) -> None:
        """Analyse one run file or CSV recording and print its metrics."""
        from benchctl.report.analyse import analyse_csv
        from benchctl.report.single import analyse_run_file, print_run
        from benchctl.report.writers import run_to_json

        if path.suffix.lower() == ".csv":
            missing = [n for n, v in (("--rate", rate), ("--column", column), ("--unit", unit))
                       if v is None]
            if missing:
                raise ConfigError(f"{path}: CSV input needs {', '.join(missing)}")
            assert rate is not None and column is not None and unit is not None
            if rate <= 0:
                raise ConfigError(f"--rate: {rate:g} is not allowed (allowed: > 0 Hz)")
            if lsb_per_g is not None and (unit is not Unit.LSB or lsb_per_g <= 0):
                raise ConfigError(f"--lsb-per-g: {lsb_per_g:g} is not allowed "
                                  "(allowed: > 0, with --unit LSB only)")
            run = analyse_csv(path, rate_hz=rate, column=column, unit=unit.value,
                              lsb_per_g=lsb_per_g or 256.0)
        else:
            if any(v is not None for v in (rate, column, unit, lsb_per_g)):
                raise ConfigError(f"{path}: --rate/--column/--unit/--lsb-per-g apply to CSV input "
                                  "only")
            run = analyse_run_file(path)
        if as_json:
            print(json.dumps(run_to_json(run), indent=2, ensure_ascii=False))
        else:
            print_run(run, sys.stdout)
        if not run.ok:
            sys.exit(EXIT_RUNS_FAILED)  # not typer.Exit (see commands/report.py)
