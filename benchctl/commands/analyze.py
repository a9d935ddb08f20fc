"""``benchctl analyze RUN.h5`` / ``benchctl analyze FILE.csv --column NAME --unit g|LSB
(--rate HZ | --time-column NAME)``.

One recording, analysed like one run of ``benchctl report`` (run files: from the raw bytes,
with the analysis settings of the campaign stored in the file); the metrics are printed as
lines (``--json``: the run's report.json entry on stdout; CSV input adds its ``timestamps``,
``torn`` and ``warnings`` sections). CSV warnings also go to stderr, one line each, and do not
change the exit code. Thin: see :mod:`benchctl.report.tools.analyze_csv`.
"""

from __future__ import annotations

import json
import sys
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from benchctl.commands.options import FilterOption, SetOption
from benchctl.errors import EXIT_RUNS_FAILED, ConfigError


class Unit(StrEnum):
    """Unit of a CSV column."""

    g = "g"
    LSB = "LSB"


class TimeUnit(StrEnum):
    """Unit of a CSV time column."""

    s = "s"
    ms = "ms"
    us = "us"
    ns = "ns"


def register(app: typer.Typer) -> None:
    """Register ``analyze`` on the app."""

    @app.command("analyze")
    def analyze_cmd(
        path: Annotated[Path, typer.Argument(help="a run file (.h5) or a CSV recording (.csv)")],
        rate: Annotated[
            float | None,
            typer.Option("--rate", help="CSV: sample rate, Hz (optional with --time-column)"),
        ] = None,
        column: Annotated[str | None, typer.Option("--column", help="CSV: column name")] = None,
        unit: Annotated[Unit | None, typer.Option("--unit", help="CSV: unit of the column")] = None,
        lsb_per_g: Annotated[
            float | None,
            typer.Option("--lsb-per-g", help="CSV with --unit LSB: scale, LSB/g (default 256)"),
        ] = None,
        time_column: Annotated[
            str | None,
            typer.Option("--time-column", help="CSV: column of per-sample timestamps (fits the "
                         "rate; reports jitter, gaps, drift)"),
        ] = None,
        time_unit: Annotated[
            TimeUnit | None,
            typer.Option("--time-unit", help="CSV: unit of --time-column (default s)"),
        ] = None,
        repair_torn: Annotated[
            bool | None,
            typer.Option("--repair-torn/--no-repair-torn",
                         help="CSV with --unit LSB: repair torn reads before PSD and Allan "
                         "(default: repair)"),
        ] = None,
        as_json: Annotated[
            bool, typer.Option("--json", help="print JSON instead of lines")
        ] = False,
        sets: SetOption = None,
        filters: FilterOption = None,
    ) -> None:
        """Analyse one run file or CSV recording and print its metrics."""
        from benchctl.report.compute.options import parse_filters, parse_sets
        from benchctl.report.render.writers import run_to_json

        overrides = parse_sets(sets or [])
        extra = parse_filters(filters or [])

        if path.suffix.lower() == ".csv":
            from benchctl.report.tools.analyze_csv import (
                CsvRequest,
                analyse_csv,
                csv_to_json,
                print_csv,
            )

            missing = [n for n, v in (("--column", column), ("--unit", unit)) if v is None]
            if rate is None and time_column is None:
                missing.append("--rate or --time-column")
            if missing:
                raise ConfigError(f"{path}: CSV input needs {', '.join(missing)}")
            assert column is not None and unit is not None
            if rate is not None and not rate > 0:
                raise ConfigError(f"--rate: {rate:g} is not allowed (allowed: > 0 Hz)")
            if lsb_per_g is not None and (unit is not Unit.LSB or not lsb_per_g > 0):
                raise ConfigError(f"--lsb-per-g: {lsb_per_g:g} is not allowed "
                                  "(allowed: > 0, with --unit LSB only)")
            if repair_torn is not None and unit is not Unit.LSB:
                raise ConfigError("--repair-torn/--no-repair-torn: not allowed with --unit "
                                  f"{unit.value} (allowed: with --unit LSB only)")
            if time_unit is not None and time_column is None:
                raise ConfigError(f"--time-unit: {time_unit.value} is not allowed "
                                  "(allowed: with --time-column only)")
            if time_column is not None and time_column == column:
                raise ConfigError(f"--time-column: {time_column!r} is not allowed "
                                  "(allowed: a column other than --column)")
            req = CsvRequest(column=column, unit=unit.value, rate_hz=rate,
                             lsb_per_g=lsb_per_g or 256.0, time_column=time_column,
                             time_unit=(time_unit or TimeUnit.s).value,
                             repair_torn=True if repair_torn is None else repair_torn,
                             sets=overrides, filters=extra)
            result = analyse_csv(path, req)
            for w in result.warnings:
                print(f"benchctl: warning: {w}", file=sys.stderr)
            if as_json:
                print(json.dumps(csv_to_json(result), indent=2, ensure_ascii=False))
            else:
                print_csv(result, sys.stdout)
            run = result.report
        else:
            from benchctl.report.tools.analyze_run import analyse_run_file, print_run

            given = (rate, column, unit, lsb_per_g, time_column, time_unit, repair_torn)
            if any(v is not None for v in given):
                raise ConfigError(f"{path}: --rate/--column/--unit/--lsb-per-g/--time-column/"
                                  "--time-unit/--repair-torn apply to CSV input only")
            run = analyse_run_file(path, overrides, extra)
            if as_json:
                from benchctl.report.compute.curves import curves_to_json
                from benchctl.report.render.writers import json_clean

                doc = {**run_to_json(run), "curves": json_clean(curves_to_json(run.curves))}
                print(json.dumps(doc, indent=2, ensure_ascii=False))
            else:
                print_run(run, sys.stdout)
        if not run.ok:
            sys.exit(EXIT_RUNS_FAILED)  # not typer.Exit (see commands/report.py)
