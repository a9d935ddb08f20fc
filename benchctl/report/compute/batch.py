"""Batch analysis of run files: raw bytes -> decoded samples -> analysis -> RunReport.

The report never trusts the stored samples: every run's raw stream bytes are decoded again
(:mod:`benchctl.report.compute.decode`), compared with the stored samples (the result is stated
in ``RunReport.raw_check``) and the *decoded* samples are analysed
(:mod:`benchctl.report.compute.analyse`).

Runs are analysed in parallel by :func:`benchctl.report.compute.pool.worker_pool` (``jobs``
forked workers, default ``os.cpu_count()``, never outliving the report); each worker returns a
small, picklable :class:`benchctl.report.model.RunReport` (plot arrays already reduced). With
``jobs == 1`` or a single run, the work runs in this process (no pickling, no extra copy of the
interpreter). With a result cache (:mod:`benchctl.report.compute.cache`), runs whose entry is
valid are not analysed at all.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import yaml

from benchctl.acquire import outdir
from benchctl.acquire.runfile import read_run
from benchctl.errors import ConfigError
from benchctl.report.compute import pool
from benchctl.report.compute.cache.key import entry_key, file_identity
from benchctl.report.compute.cache.store import ResultCache
from benchctl.report.compute.decode import decode_and_verify
from benchctl.report.model import RunReport

_ATTEMPT_RE = re.compile(r"^(\d{4,}_.+?)\.attempt(\d+)\.(failed|aborted|rejected)\.h5$")


# --------------------------------------------------------------------------- discovery


def resolve_results_dir(path: Path | None, default_root: Path = Path("results")) -> Path:
    """The results directory to report on.

    ``path`` may be a run directory (``<output>/<campaign>/<stamp>``), a campaign folder (its
    ``latest``), or an output root holding one campaign. ``None``: the latest campaign under
    ``./results``. Raises ConfigError (exit 2) when nothing is there.
    """
    root = default_root if path is None else Path(path)
    if not root.exists():
        raise ConfigError(f"{root}: results directory not found")
    if not root.is_dir():
        raise ConfigError(f"{root}: not a directory (expected a results directory)")
    found = outdir.find_latest(root)
    if found is not None and _has_runs(found):
        return found
    if _has_runs(root):
        return root
    # an output root: the run directory with the newest campaign stamp below it (never the
    # most recently modified one: writing a report into an older campaign modifies it)
    candidates = [d for c in sorted(root.iterdir()) if c.is_dir()
                  for d in [outdir.find_latest(c)] if d is not None and _has_runs(d)]
    if candidates:
        return max(candidates, key=lambda d: outdir.stamp_key(d.name))
    raise ConfigError(f"{root}: no run files (*.h5) found (expected <dir>/runs/*.h5)")


def _has_runs(d: Path) -> bool:
    runs = d / outdir.RUNS
    return (runs.is_dir() and any(runs.glob("*.h5"))) or any(d.glob("*.h5"))


def discover_run_files(results_dir: Path) -> list[Path]:
    """Run files of a results directory, in run order.

    Complete runs (``<index>_<run_id>.h5``) plus, for runs that never completed, their latest
    failed/aborted attempt file (so the report can list the error). Attempts of runs that
    completed on a retry are left out, and so are ``…rejected.h5`` files (moved away from a
    complete name by ``--resume``: they are not that run's data).
    """
    runs = results_dir / outdir.RUNS
    folder = runs if runs.is_dir() else results_dir
    complete: dict[str, Path] = {}
    attempts: dict[str, tuple[int, Path]] = {}
    for p in sorted(folder.glob("*.h5")):
        if p.name.startswith("."):
            continue
        m = _ATTEMPT_RE.match(p.name)
        if m:
            if m.group(3) == "rejected":  # moved aside by --resume: not this run's data
                continue
            key, k = m.group(1), int(m.group(2))
            if key not in attempts or attempts[key][0] < k:
                attempts[key] = (k, p)
        else:
            complete[p.stem] = p
    chosen = dict(complete)
    for key, (_, p) in attempts.items():
        chosen.setdefault(key, p)
    return [chosen[k] for k in sorted(chosen)]


# --------------------------------------------------------------------------- per-run work


def campaign_analysis_section(campaign_yaml: str) -> dict[str, Any]:
    """The ``analysis:`` mapping of a campaign's YAML text ({} when absent)."""
    try:
        data = yaml.safe_load(campaign_yaml) if campaign_yaml else None
    except yaml.YAMLError:
        return {}
    section = data.get("analysis") if isinstance(data, dict) else None
    return dict(section) if isinstance(section, dict) else {}


#: draws a run's figures: RunReport -> {kind: SVG text} (a renderer's, passed in by the caller)
Render = Callable[[RunReport], dict[str, str]]


def analyse_file(path: str, settings_override: dict[str, Any] | None = None,
                 render: Render | None = None, decode_workers: int = 1) -> RunReport:
    """Worker entry point: one run file -> RunReport (never raises for a bad run).

    ``render``: also draw the run's plots (SVG) with it, in the worker, so the HTML page only
    assembles them (a module-level function: it is sent to the worker processes).
    ``decode_workers``: processes for the raw re-decode (only outside a worker pool).
    """
    from benchctl.report.compute.analyse import analyse_run

    p = Path(path)
    try:
        run = read_run(p)
    except ConfigError as exc:
        return RunReport(path=path, run_id=p.stem, index=index_of(p), status="unreadable",
                         error=str(exc))
    base = RunReport(path=path, run_id=run.spec.run_id, index=run.spec.index, status=run.status,
                     error=run.error, settings=run.spec.settings(),
                     bench=run.bench.model_dump(mode="json"), campaign_name=run.spec.campaign,
                     campaign_text=run.campaign_yaml, metadata=dict(run.metadata),
                     versions={k[len("version_"):]: str(v) for k, v in run.attrs.items()
                               if k.startswith("version_")})
    if run.status != "complete":
        return base
    settings = (campaign_analysis_section(run.campaign_yaml) if settings_override is None
                else settings_override)
    try:
        decoded = decode_and_verify(p, run.n_samples, decode_workers)
        report = analyse_run(base, run, decoded, settings)
        del decoded
        if render is not None and report.ok:
            report.svgs = render(report)  # rendered here: in parallel, in the worker
    except (OSError, ValueError, KeyError, RuntimeError, ArithmeticError) as exc:
        # a damaged dataset or data the analysis cannot handle: this run is listed as not
        # analysed (with the reason) and the others are still reported
        base.error = f"not analysed: {type(exc).__name__}: {' '.join(str(exc).split())[:300]}"
        return base
    return report


def index_of(p: Path) -> int:
    """The run index a file name starts with (-1 when none)."""
    m = re.match(r"^(\d+)_", p.name)
    return int(m.group(1)) if m else -1


# --------------------------------------------------------------------------- batch


def default_jobs() -> int:
    """Worker processes by default: the number of CPUs."""
    return os.cpu_count() or 1


def check_jobs(jobs: int | None) -> int:
    """``--jobs`` (None: :func:`default_jobs`); ConfigError (exit 2) when below 1."""
    jobs = default_jobs() if jobs is None else jobs
    if jobs < 1:
        raise ConfigError(f"--jobs: {jobs} is not allowed (allowed: 1 or more)")
    return jobs


def analyse_files(paths: Sequence[Path], jobs: int | None = None,
                  settings_override: dict[str, Any] | None = None,
                  progress: Callable[[int, int], None] | None = None,
                  render: Render | None = None,
                  cache: ResultCache | None = None) -> list[RunReport]:
    """Analyse every run file, ``jobs`` at a time; results in the order of ``paths``;
    ``render``: as for :func:`analyse_file`.

    ``cache`` (needs ``settings_override``): a run whose entry is valid under its key
    (:mod:`benchctl.report.compute.cache.key`) is taken from it, not analysed; every run
    analysed completely is stored in it as soon as it is done.
    ``progress(done, total)``, when given, is called with 0 first and after each finished run
    (in this process, in completion order)."""
    jobs = check_jobs(jobs)
    total = len(paths)
    if progress is not None:
        progress(0, total)
    if cache is None or settings_override is None:
        keys: list[str | None] = [None] * total
        found: list[RunReport | None] = [None] * total
    else:
        keys = [cache_key(p, settings_override, render) for p in paths]
        found = [None if k is None else cache.load(p, k) for p, k in zip(paths, keys,
                                                                            strict=True)]
    todo = [i for i, r in enumerate(found) if r is None]
    if progress is not None and len(todo) < total:
        progress(total - len(todo), total)
    out = _analyse_some([str(paths[i]) for i in todo], jobs, settings_override, render,
                        progress, total - len(todo), total,
                        lambda j, r: _store(cache, paths[todo[j]], keys[todo[j]], r))
    for i, r in zip(todo, out, strict=True):
        found[i] = r
    return [r for r in found if r is not None]


def cache_key(path: Path, settings: dict[str, Any], render: Render | None) -> str | None:
    """The cache key of one run file under ``settings`` (None: the file cannot be hashed)."""
    try:
        ident = file_identity(Path(path))
    except OSError:
        return None
    name = None if render is None else f"{render.__module__}.{render.__qualname__}"
    return entry_key(ident, settings, name)


def _store(cache: ResultCache | None, path: Path, key: str | None, report: RunReport) -> None:
    if cache is not None and key is not None and report.ok:
        cache.save(path, key, report)


def _analyse_some(args: list[str], jobs: int, settings_override: dict[str, Any] | None,
                  render: Render | None, progress: Callable[[int, int], None] | None,
                  done_before: int, total: int,
                  finished: Callable[[int, RunReport], None]) -> list[RunReport]:
    """:func:`analyse_file` of each of ``args`` (``jobs`` at a time); ``finished(i, report)``
    in this process as each is done, then ``progress(done_before + done, total)``."""
    if jobs == 1 or len(args) <= 1:
        # in this process; a single long run still gets ``jobs`` (max 2) decode processes
        out = []
        for a in args:
            pool.check_interrupted()  # a signal whose exception a finaliser swallowed
            out.append(analyse_file(a, settings_override, render, decode_workers=min(jobs, 2)))
            finished(len(out) - 1, out[-1])
            if progress is not None:
                progress(done_before + len(out), total)
        return out
    # Import the analysis stack here, once: forked workers inherit it instead of each paying
    # the scipy import time (the renderer's module is imported already: ``render`` is in it).
    import benchctl.report.compute.analyse  # noqa: F401

    argsets = [(a, settings_override, render) for a in args]
    count = [0]

    def done(i: int, report: RunReport) -> None:
        count[0] += 1
        finished(i, report)
        if progress is not None:
            progress(done_before + count[0], total)

    with pool.worker_pool(min(jobs, len(args))) as workers:
        return workers.map(analyse_file, argsets, done)
