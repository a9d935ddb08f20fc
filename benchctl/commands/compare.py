"""``benchctl compare A B [--tolerance METRIC=PCT|METRIC=Kσ …] [--out FILE.html] [--json]``.

A and B are results directories (as for ``benchctl report``) or run files (as for ``benchctl
analyze``); both are analysed from their raw bytes, runs are paired (run id, else settings) and
every metric both runs of a pair have is shown with its standard errors, its difference, %
difference and difference in standard errors. Exit 1 when a ``--tolerance`` is breached or
cannot judge a pair. Thin: see :mod:`benchctl.report.tools.compare`.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer

from benchctl.commands.options import NoCacheOption
from benchctl.errors import EXIT_RUNS_FAILED, ConfigError


def _runs(path: Path, jobs: int | None,
          use_cache: bool = True) -> tuple[list, str]:  # type: ignore[type-arg]
    if path.is_file():
        from benchctl.report.tools.analyze_run import analyse_run_file

        return [analyse_run_file(path)], str(path)
    if not path.exists():
        raise ConfigError(f"{path}: not found (expected a results directory or a run file)")
    from benchctl.report.service import build_report

    report, _ = build_report(path, jobs=jobs, use_cache=use_cache)
    return report.runs, report.results_dir


def register(app: typer.Typer) -> None:
    """Register ``compare``."""

    @app.command("compare")
    def compare_cmd(
        a: Annotated[Path, typer.Argument(help="results directory or run file A")],
        b: Annotated[Path, typer.Argument(help="results directory or run file B")],
        tolerance: Annotated[
            list[str] | None,
            typer.Option("--tolerance", help="METRIC=PCT: exit 1 when |% difference| > PCT; "
                         "METRIC=Kσ (or Ksigma): when |B − A| > K combined standard errors "
                         "(repeatable; both for one metric: the larger allowance)"),
        ] = None,
        out: Annotated[
            Path | None,
            typer.Option("--out", help="write an HTML page with ADEV/ASD overlays here"),
        ] = None,
        jobs: Annotated[
            int | None,
            typer.Option("--jobs", "-j", help="worker processes (default: number of CPUs)"),
        ] = None,
        as_json: Annotated[
            bool, typer.Option("--json", help="print a machine-readable JSON document")
        ] = False,
        no_cache: NoCacheOption = False,
    ) -> None:
        """Compare the metrics of two results directories or run files."""
        from benchctl.report.tools import compare as cmp_mod

        tolerances = cmp_mod.parse_tolerances(tolerance or [])
        if out is not None and out.suffix.lower() not in (".html", ".htm"):
            raise ConfigError(f"--out {out}: not allowed (allowed: a FILE.html)")
        runs_a, label_a = _runs(a, jobs, not no_cache)
        runs_b, label_b = _runs(b, jobs, not no_cache)
        cmp = cmp_mod.compare_runs(runs_a, runs_b, tolerances)
        if as_json:
            print(json.dumps(cmp_mod.comparison_json(cmp), indent=2, allow_nan=False))
        else:
            print(f"A: {label_a}\nB: {label_b}")
            for line in cmp_mod.text_lines(cmp):
                print(line)
        for m in cmp_mod.missing_tolerance_metrics(cmp, tolerances):
            print(f"benchctl: warning: --tolerance {m}: no pair has this metric in both runs",
                  file=sys.stderr)
        if out is not None:
            from benchctl.report.files import atomic_write_text

            try:
                out.parent.mkdir(parents=True, exist_ok=True)
                atomic_write_text(out, cmp_mod.render_html(cmp, label_a, label_b))
            except OSError as exc:
                raise ConfigError(f"{out}: cannot write ({exc.strerror})") from None
            if not as_json:
                print(f"wrote {out}")
        n = len(cmp.breaches)
        unjudged = sum(r.verdict == "UNJUDGED" for _, r in cmp.breaches)
        if not as_json:
            print(f"compare: {len(cmp.pairs)} pairs, {n} tolerance breaches"
                  + (f" ({unjudged} unjudged)" if unjudged else "")
                  + (f" ({len(tolerances)} tolerances)" if tolerances else ""))
        if n:
            sys.exit(EXIT_RUNS_FAILED)  # not typer.Exit (see commands/report.py)
