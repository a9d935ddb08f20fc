"""``benchctl report [RESULTS_DIR] [--check] [--jobs N] [--out DIR] [--set K=V] [--filter F]``.

Analyses every run of a results directory from its raw bytes (in parallel; a run whose
result is in RESULTS_DIR/.cache under the same file, settings and code is reused), writes
report.html, report.json and summary.csv (a report with a selection or other analysis
settings into ``reports/<hash>/``: it never overwrites the campaign's report), prints the
run table, and with ``--check`` judges the campaign's ``limits:`` and ``expect:`` (exit 1
when one fails). Thin: the work is in
:mod:`benchctl.report.service`.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from benchctl.commands.options import FilterOption, NoCacheOption, SetOption
from benchctl.errors import EXIT_OK, EXIT_RUNS_FAILED


def _open_in_browser(url: str) -> bool:
    """Open ``url`` with :mod:`webbrowser`; False when no browser could be started (none
    installed, no display, or it failed)."""
    import webbrowser

    try:
        return bool(webbrowser.open(url))
    except webbrowser.Error:
        return False


def register(app: typer.Typer) -> None:
    """Register ``report`` on the app."""

    @app.command("report")
    def report_cmd(
        results_dir: Annotated[
            Path | None,
            typer.Argument(help="results directory (default: latest campaign under ./results)"),
        ] = None,
        check: Annotated[
            bool, typer.Option("--check", help="judge the campaign's limits and expected values "
                               "(expect:); exit 1 on failure")
        ] = False,
        jobs: Annotated[
            int | None,
            typer.Option("--jobs", "-j", help="worker processes (default: number of CPUs)"),
        ] = None,
        out: Annotated[
            Path | None,
            typer.Option("--out", help="write the report files here (default: RESULTS_DIR; "
                         "with --only, -k, --set or --filter RESULTS_DIR/reports/<hash>/)"),
        ] = None,
        open_page: Annotated[
            bool, typer.Option("--open", help="open report.html in the web browser")
        ] = False,
        sets: SetOption = None,
        filters: FilterOption = None,
        only: Annotated[
            str | None,
            typer.Option("--only", help="report only these run indices, e.g. 3,5,7-9"),
        ] = None,
        select: Annotated[
            list[str] | None,
            typer.Option("-k", help="report only runs matching: key=value on settings or a "
                         "substring (repeatable; all must match)"),
        ] = None,
        no_cache: NoCacheOption = False,
    ) -> None:
        """Analyse a campaign's runs from their raw data and write the report."""
        from benchctl.report.compute.options import make_selection, parse_filters, parse_sets

        selection = make_selection(only, select)
        extra = parse_filters(filters or [])
        set_values = parse_sets(sets or [])
        if not no_cache:
            from benchctl.report.compute.batch import check_jobs

            check_jobs(jobs)  # an invalid option is an error also when nothing is recomputed
            # the same report again, nothing changed: its files are re-used, not rewritten
            # (decided without importing the analysis or the page: docs/report.md)
            from benchctl.report.compute.cache.report_entry import find_current

            stored = find_current(results_dir, out, set_values, extra, selection)
            if stored is not None:
                _print_stored(stored, check, open_page)
                return
        from benchctl.report.compute.pool import check_interrupted, interrupt_on_signals
        from benchctl.report.progress import report_progress
        from benchctl.report.render.terminal import print_report
        from benchctl.report.service import (
            build_report,
            print_cache_line,
            print_check,
            remember,
            write_outputs,
        )

        with interrupt_on_signals():  # SIGINT/SIGTERM: workers ended, no temp file left, 130
            with report_progress() as progress:
                report, info = build_report(results_dir, jobs=jobs, sets=set_values,
                                            selection=selection, progress=progress,
                                            filters=extra, use_cache=not no_cache)
            check_interrupted()
            written = write_outputs(report, out)
            remember(report, info, written)
            print_cache_line(report.cache, sys.stderr)
        print_report(report, sys.stdout)
        _print_after(report, written, "wrote", open_page)
        if check:
            failures = print_check(report, info, sys.stdout)
            # sys.exit, not typer.Exit: app(standalone_mode=False) returns Exit codes unused
            sys.exit(EXIT_RUNS_FAILED if failures else EXIT_OK)


def _print_after(report: Any, paths: list[Path], verb: str, open_page: bool) -> None:
    """The selection line, one ``<verb> PATH`` line per file, the page's URL (and --open)."""
    if report.selection:
        from benchctl.report.tables import selection_text

        print("selection: " + selection_text(report.selection, report.selection["runs"],
                                             report.selection["of"]))
    for p in paths:
        print(f"{verb} {p}")
    page = next((p for p in paths if p.name == "report.html"), None)
    if page is not None:
        url = page.resolve().as_uri()
        print(f"report: {url}")
        if open_page and not _open_in_browser(url):
            print(f"--open: no web browser could be opened here; the page is {page.resolve()}",
                  file=sys.stderr)


def _print_stored(stored: Any, check: bool, open_page: bool) -> None:
    """A report that is current: what the report printed, from the stored report (the same
    table, notes and ``--check`` verdict and exit code), ``kept`` instead of ``wrote``."""
    from benchctl.report.render.terminal import print_report

    report = stored.report
    print(f"report: cache: report current, nothing changed since {report.generated_utc}: "
          f"its files in {stored.folder} re-used (key {stored.key[:12]})", file=sys.stderr)
    print_report(report, sys.stdout)
    _print_after(report, stored.paths, "kept", open_page)
    if check:
        sys.stdout.write(stored.check_text)
        sys.exit(EXIT_RUNS_FAILED if stored.check_failed else EXIT_OK)
