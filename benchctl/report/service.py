"""The report use-case: results directory -> CampaignReport -> files (used by the CLI)."""

from __future__ import annotations

import hashlib
import json
import platform
from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any, TextIO

from benchctl.acquire.outdir import campaign_copy_for
from benchctl.acquire.runfile import RunData, read_run
from benchctl.errors import ConfigError, OutputError
from benchctl.report.compute import batch
from benchctl.report.compute import expect as expect_mod
from benchctl.report.compute import limits as limits_mod
from benchctl.report.compute.cache import report_entry
from benchctl.report.compute.cache.store import cache_for
from benchctl.report.compute.campaign_info import CampaignInfo, load_campaign_info
from benchctl.report.compute.curves import write_curves
from benchctl.report.compute.figures import campaign_figures
from benchctl.report.compute.filters_campaign import campaign_filter_table
from benchctl.report.compute.mechanism import mechanism_verdict
from benchctl.report.compute.mismatch.campaign import mismatch_campaign
from benchctl.report.compute.notes import hoist_common_notes
from benchctl.report.compute.options import Selection, apply_overrides
from benchctl.report.compute.provenance import provenance, settings_source
from benchctl.report.files import write_files
from benchctl.report.model import CampaignReport
from benchctl.report.render import writers
from benchctl.report.render.figures import run_figures
from benchctl.report.render.html import page as html
from benchctl.report.tools.export import run_key

CURVES_H5 = "curves.h5"
REPORT_HTML = "report.html"
REPORT_JSON = "report.json"
SUMMARY_CSV = "summary.csv"
#: folder of a run directory that holds the variant reports (``reports/<variant id>/``)
VARIANTS = "reports"


def versions() -> dict[str, str]:
    """Versions of everything that shapes the numbers (for report.json)."""
    out = {"python": platform.python_version()}
    for dist in ("benchctl", "numpy", "scipy", "h5py", "matplotlib", "pydantic"):
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:
            out[dist] = "unknown"
    return out


def build_report(results_dir: Path | None, *, jobs: int | None = None,
                 sets: dict[str, Any] | None = None, selection: Selection | None = None,
                 progress: Callable[[int, int], None] | None = None,
                 filters: Sequence[Any] = (), use_cache: bool = True) -> tuple[
        CampaignReport, CampaignInfo]:
    """Find, check and analyse every run of ``results_dir``; ConfigError (exit 2) on bad input.

    Every run file is opened first (cheap: metadata and the last chunk of each dataset). A
    foreign, corrupt or crafted file does not stop the report: it is listed as ``unreadable``
    (with the reason) and the other runs are reported. Only when no run file is readable is
    that an error (exit 2, one line naming the first bad file).

    ``sets``: ``--set`` overrides of the analysis settings (:mod:`benchctl.report.compute.options`);
    ``filters``: ``--filter`` specs, appended to the settings' ``filters``;
    ``selection``: only the runs it matches are analysed and reported; ``progress``: passed to
    :func:`benchctl.report.compute.batch.analyse_files`; ``use_cache``: reuse and store run
    results in ``<results dir>/.cache`` (:mod:`benchctl.report.compute.cache`; the lookups
    are counted in ``CampaignReport.cache``).
    """
    folder = batch.resolve_results_dir(results_dir)
    paths = batch.discover_run_files(folder)
    if not paths:
        raise ConfigError(f"{folder}: no run files (*.h5) found")
    copy = campaign_copy_for(folder)
    # hashed before anything is read: a file changed meanwhile gives another key next time
    inputs = report_entry.inputs_digest(folder, paths, copy, sets, filters, selection)
    readable: list[RunData] = []
    first_error: ConfigError | None = None
    total = len(paths)
    chosen: list[Path] = []
    covered: list[RunData] = []  # the readable runs the report covers (its provenance)
    for p in paths:
        run: RunData | None = None
        try:
            run = read_run(p)
        except ConfigError as exc:
            first_error = first_error or exc
            ident: tuple[int, str, dict[str, Any]] = (batch.index_of(p), p.stem, {})
        else:
            readable.append(run)
            # -k selects on the experiment's metadata like on the settings (keys never clash)
            ident = (run.spec.index, run.spec.run_id, {**run.metadata, **run.spec.settings()})
        if selection is None or not selection.active or selection.matches(*ident):
            chosen.append(p)
            if run is not None:
                covered.append(run)
    if not readable:
        assert first_error is not None
        raise ConfigError(f"no readable run file in {folder}: {first_error}")
    if not chosen:
        assert selection is not None
        raise ConfigError(f"{folder}: the selection {selection.describe()} matches none of "
                          f"the {total} runs")
    paths = chosen
    first = readable[0]
    info = load_campaign_info(copy, first.campaign_yaml, str(first.path))
    info.notes += campaign_copy_notes(copy, readable)
    settings = apply_overrides(info.settings, sets or {}, filters).model_dump(mode="json")
    cache = cache_for(folder) if use_cache else None
    runs = batch.analyse_files(paths, jobs=jobs, settings_override=settings, progress=progress,
                               render=run_figures, cache=cache)
    report = CampaignReport(
        results_dir=str(folder),
        campaign_name=first.spec.campaign,
        runs=runs,
        analysis_settings=settings,
        versions=versions(),
        generated_utc=datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        campaign_path=info.source,
        notes=[*info.notes, *hoist_common_notes(runs)],
        cache=None if cache is None else cache.summary(),
        inputs_sha256=inputs,
    )
    report.expectations = expect_mod.evaluate(runs, info.expectations)
    report.mechanism = mechanism_verdict(report.runs)
    report.filters_campaign = campaign_filter_table(report.good_runs)
    report.mismatch = mismatch_campaign(report.good_runs, settings)
    campaign_figures(report)
    if selection is not None and selection.active:
        report.selection = {**(selection.to_json() or {}), "runs": len(runs), "of": total}
    report.variant = variant_of(folder, selection, sets or {}, filters, settings)
    report.provenance = provenance(covered or readable, report_versions=report.versions,
                                   settings_from=settings_source(
                                       settings, info.settings.model_fields_set, sets or {},
                                       bool(filters)))
    return report, info


def print_cache_line(cache: dict[str, Any] | None, stream: TextIO) -> None:
    """One line on what the result cache gave (nothing without a cache, ``--no-cache``)."""
    if cache is None:
        return
    n = cache["reused"] + cache["analysed"]
    print(f"report: cache: {cache['reused']} of {n} runs reused from {cache['folder']}",
          file=stream)
    if cache.get("write_error"):
        print(f"report: cache: results not stored ({cache['write_error']})", file=stream)


def variant_of(folder: Path, selection: Selection | None, sets: dict[str, Any],
               filters: Sequence[Any], settings: dict[str, Any]) -> dict[str, Any] | None:
    """What a report with ``--only``/``-k``, ``--set`` or ``--filter`` is a variant of (None:
    the campaign's default report).

    ``id``: the first 8 hex digits of the SHA-256 of the options in a canonical form (run
    indices sorted, ``-k`` expressions sorted, each ``--set`` value as validated, each
    ``--filter`` as its validated parameters, in order), so the same options give the same
    folder ``reports/<id>/``; ``options``: the options as given; ``text``: them as one line;
    ``of``: the run directory; ``parent_report``: its default report.html.
    """
    active = selection is not None and selection.active
    if not (active or sets or filters):
        return None
    from benchctl.analysis.filters.spec import filter_label

    options: dict[str, Any] = {}
    canonical: dict[str, Any] = {}
    if active:
        assert selection is not None
        options.update(only=selection.only_text, k=list(selection.exprs))
        canonical.update(only=sorted(selection.only) if selection.only is not None else None,
                         k=sorted(selection.exprs))
    if sets:
        options["set"] = dict(sets)
        canonical["set"] = {k: settings.get(k) for k in sorted(sets)}
    if filters:
        options["filter"] = [filter_label(f) for f in filters]
        canonical["filter"] = [f.model_dump(mode="json") for f in filters]
    text = " ".join([*(f"--set {k}={v if isinstance(v, str) else json.dumps(v)}"
                       for k, v in options.get("set", {}).items()),
                     *(f"--filter {f}" for f in options.get("filter", []))])
    if active:
        assert selection is not None
        text = f"{selection.describe()} {text}".strip()
    digest = hashlib.sha256(json.dumps(canonical, sort_keys=True, separators=(",", ":"),
                                       default=str).encode()).hexdigest()[:8]
    of = folder.resolve()  # the stamp directory, not a ``latest`` link that moves on
    return {"id": digest, "options": options, "text": text, "of": str(of),
            "parent_report": str(of / REPORT_HTML)}


def default_out(report: CampaignReport) -> Path:
    """Where a report is written without ``--out``: the run directory for the campaign's
    default report, ``<run dir>/reports/<variant id>/`` for a variant (so a variant never
    overwrites the default report, nor one variant another)."""
    folder = Path(report.results_dir)
    return folder if report.variant is None else folder / VARIANTS / report.variant["id"]


def campaign_copy_notes(copy: Path | None, runs: list[RunData]) -> list[str]:
    """A note when the campaign.yaml copy (where limits and analysis settings are read from)
    differs from the campaign text recorded in the run files."""
    if copy is None:
        return []
    try:
        text = copy.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return []
    differ = [r for r in runs if r.campaign_yaml != text]
    if not differ:
        return []
    return [f"{copy} differs from the campaign text recorded in {len(differ)} of {len(runs)} "
            f"run files (e.g. {differ[0].path.name}); limits and analysis settings are read "
            "from the copy"]


def write_outputs(report: CampaignReport, out: Path | None = None) -> list[Path]:
    """Write curves.h5, report.html, report.json and summary.csv into ``out`` (default:
    :func:`default_out`)."""
    folder = default_out(report) if out is None else Path(out)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"{folder}: cannot create output directory ({exc.strerror})") from None
    # the curves file first (atomic on its own), then html, json and csv rendered first and
    # renamed together: those three are always of one report. report.json holds the
    # report-level key and the SHA-256 of the other three (docs/report.md, *Result cache*)
    report.cache_key = report_entry.report_key(report.inputs_sha256, out)
    try:
        curves_path = write_curves(folder / CURVES_H5, [
            (run_key(r), r.settings, r.curves) for r in report.runs if r.ok and r.curves],
            {"campaign": report.campaign_name, "generated_utc": report.generated_utc,
             "results_dir": report.results_dir})
        page = html.render(report, folder)
        csv_text = writers.summary_csv_text(report)
        report.files_sha256 = {CURVES_H5: report_entry.sha256_file(curves_path),
                               REPORT_HTML: _sha256(page), SUMMARY_CSV: _sha256(csv_text)}
        written = write_files([
            (folder / REPORT_HTML, page),
            (folder / REPORT_JSON, writers.report_json_text(report)),
            (folder / SUMMARY_CSV, csv_text),
        ])
        return [curves_path, *written]
    except OSError as exc:
        raise OutputError(f"{folder}: cannot write the report files "
                          f"({' '.join(str(exc).split())})") from None


def _sha256(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def remember(report: CampaignReport, info: CampaignInfo, written: Sequence[Path]) -> None:
    """Store the report just written (its key, folder, files' SHA-256, the report without its
    plot data and the ``--check`` verdict) in the result cache, so that the same report again
    re-uses the files (:func:`benchctl.report.compute.cache.report_entry.find_current`).
    Nothing without a cache (``--no-cache``) or a key; a failure to store is said on the
    cache summary (``write_error``) and never stops the report."""
    if report.cache is None or report.cache_key is None or not written:
        return
    import io

    buf = io.StringIO()
    failed = bool(print_check(report, info, buf))
    files = {**report.files_sha256,
             REPORT_JSON: _sha256(writers.report_json_text(report))}
    error = report_entry.save(Path(report.cache["folder"]), report_entry.StoredReport(
        key=report.cache_key, folder=Path(written[0]).parent, files=files, report=report,
        check_text=buf.getvalue(), check_failed=failed))
    if error and not report.cache.get("write_error"):
        report.cache["write_error"] = error


def check_limits(report: CampaignReport, info: CampaignInfo) -> list[str]:
    """Failure lines of ``--check``: each failed limit (``LIMIT FAIL``), each breached or
    unmatched expectation (``EXPECT FAIL``), and each run that was not analysed (``RUN FAIL``)."""
    lines = [f"LIMIT FAIL {f.line()}" for f in limits_mod.check(report.runs, info.limits)]
    lines += expect_mod.check_lines(report, info.expectations)
    lines += [f"RUN FAIL run {r.index} {r.run_id}: {r.status}: {r.error}"
              for r in report.bad_runs]
    return lines


def print_check(report: CampaignReport, info: CampaignInfo, stream: TextIO) -> list[str]:
    """Print the ``--check`` verdict; returns the failure lines (empty: all passed). The
    campaign's notes are printed with the run table
    (:func:`benchctl.report.render.terminal.print_report`)."""
    lines = check_limits(report, info)
    for line in lines:
        print(line, file=stream)
    n, n_exp = len(info.limits), len(info.expectations)
    if n == 0 and n_exp == 0:
        print("check: the campaign defines no limits and no expectations: only whether every "
              "run was analysed is checked", file=stream)
    exp = f", {n_exp} expectations" if n_exp else ""
    if lines:
        print(f"check: FAILED ({len(lines)} failures, {n} limits{exp}, {len(report.runs)} "
              "runs)", file=stream)
    else:
        met = f", {len(report.expectations)} expected values met" if n_exp else ""
        print(f"check: passed ({n} limits x {len(report.good_runs)} runs{met})", file=stream)
    return lines
