"""``benchctl run``: a campaign from file to run directory, crash-safe and resumable.

:func:`run_campaign` installs the signal handlers first, then loads and expands the campaign,
picks and verifies the run directory of a resume (:mod:`benchctl.acquire.rundir`), checks the
output location and its free space, takes the bench locks, makes the output directory, writes
the journal and the summary, and hands the plan to the one executor
(:func:`benchctl.acquire.executor.execute`) with the real device backend
(:class:`benchctl.acquire.device_backend.DeviceBackend`). It returns a
:class:`CampaignSummary` whose ``exit_code`` follows benchctl.errors (0 all complete, 1 some
failed or not run, 3 a bench lost to somebody else with runs left, 130 interrupted). Before
any run starts, invalid input and unusable output raise ConfigError/OutputError (2), busy
benches BenchLocked (3), a signal Interrupted (130); labgrid benches are watched
(:mod:`benchctl.bench.labgrid.watch`).

File rules (docs/automation.md): a complete run goes to ``runs/<index>_<run_id>.h5``, never
written again; other attempts to ``…attempt<k>.<status>.h5`` (fresh ``k``); a resume trusts
complete files over the journal.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import threading
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import benchctl
from benchctl.acquire import outdir
from benchctl.acquire.backend import Backend, Reporter, RetryPolicy, RunOutcome
from benchctl.acquire.device_backend import DeviceBackend
from benchctl.acquire.executor import ExecContext, execute
from benchctl.acquire.journal import Journal, journal_state, read_journal, utc_now_iso
from benchctl.acquire.outdir import atomic_write_text
from benchctl.acquire.resume import (
    bench_hash,
    bench_text,
    lock_run_dir,
    resume_changes,
    scan_existing,
)
from benchctl.acquire.rundir import check_new_output, resume_target, verify_run_dir
from benchctl.acquire.signals import Signals
from benchctl.acquire.space import (
    RESERVE_BYTES,
    RESERVE_PER_RUN,
    SpaceGuard,
    estimate_run_bytes,
    existing_ancestor,
    memory_shortfall,
)
from benchctl.bench.config import BenchConfig
from benchctl.bench.labgrid.hold import hold_places
from benchctl.bench.labgrid.watch import watches_for
from benchctl.bench.locking import lock_all, lock_key
from benchctl.campaign.spec import RunSpec
from benchctl.errors import (
    EXIT_BENCH_UNAVAILABLE,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_RUNS_FAILED,
    BenchUnavailable,
    CampaignStopped,
    ConfigError,
    OutputError,
    UserError,
)


@dataclass
class RunOptions:
    """Options of ``benchctl run`` (see docs/automation.md)."""

    campaign: Path
    benches: list[Path] = field(default_factory=list)
    out: Path | None = None
    resume: bool = False
    resume_dir: Path | None = None
    force: bool = False
    fail_fast: bool = False
    policy: RetryPolicy = field(default_factory=RetryPolicy)
    #: longest wait for a busy labgrid place (through a reservation) before the first run, s
    wait_s: float = 0.0
    #: longest labgrid coordinator outage a running campaign waits out, s
    outage_max_s: float = 3600.0
    metadata: dict[str, str | int | float] = field(default_factory=dict)  # --md, over the file's

    def check(self) -> None:
        """ConfigError (exit 2) for retry options or waits out of bounds (0..MAX_WAIT_S s)."""
        self.policy.check()
        for opt, v in (("--wait", self.wait_s), ("--outage-max", self.outage_max_s)):
            if not (isinstance(v, int | float) and 0 <= v <= MAX_WAIT_S):
                raise ConfigError(f"{opt} {v}: not allowed (allowed: 0..{MAX_WAIT_S:g} s)")


#: Bound of ``--wait`` and ``--outage-max``, s (7 days).
MAX_WAIT_S = 7 * 86400.0


@dataclass
class CampaignSummary:
    """Result of ``benchctl run``; ``as_dict()`` is printed by ``--json`` and is summary.json."""

    campaign: str
    run_dir: str
    status: str  # complete | failed | stopped (a bench was lost) | interrupted
    exit_code: int
    started: str
    ended: str
    resumed: bool
    force: bool
    benches: list[str]
    runs: list[RunOutcome]
    notes: list[str] = field(default_factory=list)
    #: why no further run was started (e.g. not enough free space), None if not stopped early
    stop_reason: str | None = None

    def counts(self) -> dict[str, int]:
        c = {"total": len(self.runs), "complete": 0, "failed": 0, "aborted": 0, "pending": 0,
             "skipped": 0}
        for r in self.runs:
            c[r.status] = c.get(r.status, 0) + 1
            c["skipped"] += int(r.skipped)
        return c

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["counts"] = self.counts()
        return d


class _Notes:
    """Notes for the reporter, the summary and (once it is open) the journal."""

    def __init__(self, reporter: Reporter) -> None:
        self.items: list[str] = []
        self.reporter = reporter
        self.journal: Journal | None = None

    def add(self, msg: str) -> None:
        self.items.append(msg)
        self.reporter.note(msg)
        if self.journal is not None:
            self.journal.write("note", message=msg)

    def attach(self, journal: Journal) -> None:
        self.journal = journal
        for msg in self.items:
            journal.write("note", message=msg)


def _load(opts: RunOptions) -> tuple[Any, list[RunSpec], list[BenchConfig]]:
    from benchctl.campaign.expand import expand
    from benchctl.campaign.load import check_bench, check_capture, load_campaign, resolve_bench

    loaded = load_campaign(opts.campaign)
    plan = expand(loaded.campaign)
    if opts.benches:
        benches = [resolve_bench(loaded, p) for p in opts.benches]
    else:
        benches = [resolve_bench(loaded)]
    for b in benches:
        check_bench(loaded, b)
        check_capture(loaded, b, plan)
    why = memory_shortfall(plan, benches)
    if why is not None:
        raise ConfigError(f"{loaded.yaml.where(('capture',))}: capture: {why}")
    names = [b.name for b in benches]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigError(f"--bench: two bench configs are both named '{dup[0]}' "
                          "(bench names must be unique within a run)")
    urls = [lock_key(b.resolved_url()) for b in benches]  # 127.0.0.1 = localhost
    dupu = sorted({u for u in urls if urls.count(u) > 1})
    if dupu:
        raise ConfigError(f"--bench: two bench configs use the same port {dupu[0]}")
    return loaded, plan, benches


def _output_root(opts: RunOptions, loaded: Any) -> tuple[Path, str]:
    """``--out``, else the campaign's ``output:`` (relative to the working directory), and
    how to name it in messages."""
    if opts.out is not None:
        return opts.out, f"--out {opts.out}"
    return Path(loaded.campaign.output), f"output {loaded.campaign.output}"


def _connect(backend: Backend, benches: list[BenchConfig],
             stack: contextlib.ExitStack) -> list[tuple[BenchConfig, Any]]:
    handles: list[tuple[BenchConfig, Any]] = []
    for b in benches:
        try:
            h = backend.connect(b)
        except UserError:
            raise
        except Exception as exc:  # a handler bug must still be one line + exit 3
            detail = " ".join(str(exc).split()) or "no detail"
            raise BenchUnavailable(f"cannot open bench '{b.name}' ({b.resolved_url()}): "
                                   f"{type(exc).__name__}: {detail}") from exc
        handles.append((b, h))
        stack.callback(backend.disconnect, h)  # workers disconnect too; harmless twice
    return handles


def run_campaign(
    opts: RunOptions,
    reporter: Reporter,
    *,
    backend_factory: Callable[[dict[str, Any]], Backend] = DeviceBackend,
) -> CampaignSummary:
    """``benchctl run``: everything from the campaign file to summary.json. The signal
    handlers (SIGINT/SIGTERM/SIGHUP) come first; errors as the module docstring says, and
    CampaignStopped (1) if the journal cannot be written any more."""
    stop = threading.Event()
    with Signals(stop) as sig:
        return _run(opts, reporter, backend_factory, stop, sig)


def _run(opts: RunOptions, reporter: Reporter,
         backend_factory: Callable[[dict[str, Any]], Backend], stop: threading.Event,
         sig: Signals) -> CampaignSummary:
    opts.check()
    loaded, plan, benches = _load(opts)
    sig.check("while loading the campaign")
    name = loaded.campaign.name
    cc = {"name": name, "path": str(loaded.path), "text": loaded.text, "sha256": loaded.sha256,
          "metadata": {**loaded.campaign.metadata, **opts.metadata}}  # --md wins
    backend = backend_factory(cc)
    bench_info = {b.name: {"url": b.resolved_url(), "sha256": bench_hash(b)} for b in benches}
    root, label = _output_root(opts, loaded)
    notes = _Notes(reporter)
    width = outdir.index_width(len(plan))
    reserve = RESERVE_BYTES + RESERVE_PER_RUN * len(plan)
    context_bytes = len(loaded.text.encode()) + 2 * max(len(b.model_dump_json()) for b in benches)

    def need(spec: RunSpec) -> int:
        return estimate_run_bytes(spec, benches[0], context_bytes)

    with contextlib.ExitStack() as stack:
        changes: list[str] = []
        state = None
        run_dir = resume_target(opts.resume_dir, root, name) if opts.resume else None
        if opts.resume and run_dir is None:
            notes.add(f"--resume: nothing to resume for campaign '{name}' under "
                      f"{outdir.campaign_root(root, name)}; starting a new run directory")
        if run_dir is not None:
            info = verify_run_dir(run_dir, name, len(plan))
            width = info.width
            stack.enter_context(lock_run_dir(run_dir))
            if info.legacy:
                _guard_os(run_dir, lambda: outdir.write_marker(run_dir, name, width))
                notes.add(f"{run_dir} predates {outdir.MARKER}; wrote one (its journal shows "
                          f"it is campaign '{name}')")
            state = journal_state(read_journal(run_dir / outdir.JOURNAL))
            if state.start is not None:
                changes = resume_changes(state.start, loaded.sha256, bench_info)
            elif (run_dir / outdir.CAMPAIGN_COPY).is_file():  # killed before its first event
                copy = (run_dir / outdir.CAMPAIGN_COPY).read_text(encoding="utf-8",
                                                                  errors="replace")
                if copy != loaded.text:
                    changes = ["campaign text changed (differs from the copy in the run dir)"]
            if changes and not opts.force:
                raise ConfigError(f"--resume {run_dir}: {changes[0]} since that run"
                                  + (f" (and {len(changes) - 1} more)" if len(changes) > 1
                                     else "") + "; use --force to resume anyway")
            for c in changes:
                notes.add(f"--force: {c}")
        resuming = run_dir is not None
        if not resuming:
            check_new_output(root, name, label)
            why = SpaceGuard(existing_ancestor(outdir.campaign_root(root, name)),
                             reserve).shortfall(need(plan[0]))
            if why is not None:
                raise OutputError(f"{label}: {why}; nothing was started")
        sig.check("before locking the benches")
        stack.enter_context(lock_all([(b.resolved_url(), b.name) for b in benches],
                                     on_stale=notes.add))
        places = stack.enter_context(hold_places(
            benches, previous=state.start.get("labgrid") if state and state.start else None,
            on_note=notes.add, on_release_problem=reporter.note, stop=stop,
            wait_s=opts.wait_s))
        sig.check("while acquiring the labgrid places")
        handles = _connect(backend, benches, stack)
        sig.check("while opening the benches")
        if run_dir is None:
            try:
                run_dir = outdir.create_run_dir(root, name, width=width)
            except OSError as exc:
                raise OutputError(f"{label}: cannot create a run directory under "
                                  f"{outdir.campaign_root(root, name)}: {exc.strerror or exc}"
                                  ) from None
            stack.enter_context(lock_run_dir(run_dir))
        rd: Path = run_dir
        _guard_os(rd, lambda: atomic_write_text(rd / outdir.CAMPAIGN_COPY, loaded.text))
        for b in benches:
            _guard_os(rd, lambda b=b: atomic_write_text(rd / f"bench-{b.name}.yaml",
                                                        bench_text(b)))
        done = (scan_existing(rd, plan, backend, state, notes.add, width=width, signals=sig)
                if resuming else {})
        pending = [s for s in plan if s.run_id not in done]
        guard = SpaceGuard(rd, reserve)
        why = guard.shortfall(need(pending[0])) if resuming and pending else None
        if why is not None:
            raise OutputError(f"--resume: {why}; nothing was started")
        sig.check("before the first run")
        journal = _guard_os(rd, lambda: stack.enter_context(Journal(rd / outdir.JOURNAL)))
        started = utc_now_iso()
        _guard_os(rd, lambda: journal.write(
            "campaign_start", campaign=name, campaign_path=str(loaded.path),
            campaign_sha256=loaded.sha256, benches=bench_info,
            benchctl_version=benchctl.__version__, pid=os.getpid(), host=socket.gethostname(),
            runs=len(plan), resume=resuming, force=opts.force, changes=changes,
            already_complete=len(done), labgrid=places, metadata=cc["metadata"],
        ))
        ctx = ExecContext(
            run_dir=rd, journal=journal, backend=backend, policy=opts.policy,
            reporter=reporter, stop=stop, fail_fast=opts.fail_fast, total=len(plan),
            extra={"benchctl_version": benchctl.__version__, "run_dir": str(rd),
                   "resumed": resuming, "force": opts.force, "forced_changes": changes,
                   "host": socket.gethostname(), "pid": os.getpid()},
            bench_extra={name: {"labgrid": rec} for name, rec in places.items()},
            width=width, space=guard, context_bytes=context_bytes,
            attempts=outdir.highest_attempts(rd / outdir.RUNS),
            why_stopped=lambda: (f"interrupted by {sig.received}: the stream was stopped "
                                 "(the data received so far is kept)") if sig.received else None,
        )

        def lab_report(bench: str, event: str, message: str, fields: dict[str, Any]) -> None:
            journal.write(event, bench=bench, message=message, **fields)
            reporter.note(message)

        ctx.watches.update(watches_for(benches, places, delay_s=opts.policy.delay_s,
                                       outage_max_s=opts.outage_max_s, stop=stop,
                                       report=lab_report))

        def poll() -> None:
            msg = sig.note()
            if msg:
                notes.add(msg)

        try:
            notes.attach(journal)
            reporter.campaign_started(len(plan), len(pending), [b.name for b in benches])
            outcomes = execute(ctx, pending, handles, poll=poll)
            poll()
            return _finish(opts, ctx, plan, done, outcomes, notes, sig, started, resuming,
                           [b.name for b in benches])
        except OSError as exc:  # the journal or summary cannot be written (disk full, EIO)
            why = " ".join(str(exc).split()) or type(exc).__name__
            with contextlib.suppress(OSError):
                journal.write("campaign_end", status="failed", exit_code=EXIT_RUNS_FAILED,
                              reason=why)
            raise CampaignStopped(f"{rd}: stopped: cannot write the journal or summary ({why}); "
                                  "complete runs are kept: free space and use --resume"
                                  ) from None


def _guard_os(run_dir: Path, action: Callable[[], Any]) -> Any:
    """Run *action*; an OSError (full disk, permissions) becomes OutputError (exit 2)."""
    try:
        return action()
    except OSError as exc:
        raise OutputError(f"{run_dir}: cannot write the run directory "
                          f"({' '.join(str(exc).split())}); nothing was started") from None


def _finish(opts: RunOptions, ctx: ExecContext, plan: list[RunSpec],
            done: dict[str, RunOutcome], outcomes: dict[str, RunOutcome], notes: _Notes,
            sig: Signals, started: str, resuming: bool, benches: list[str]) -> CampaignSummary:
    """Outcome per planned run, the exit code, campaign_end and summary.json."""
    runs = [done.get(s.run_id) or outcomes.get(s.run_id)
            or RunOutcome(s.index, s.run_id, "pending") for s in plan]
    reason = ctx.halt_reason[0] if ctx.halt_reason else None
    if sig.received is not None:
        status, code = "interrupted", EXIT_INTERRUPTED
    elif all(r.status == "complete" for r in runs):
        status, code = "complete", EXIT_OK
    elif ctx.lost and all(r.status in ("complete", "pending") for r in runs):
        status, code = "stopped", EXIT_BENCH_UNAVAILABLE  # resumable: nothing failed
        reason = reason or f"{ctx.lost[0][1]}; --resume continues"
    else:
        status, code = "failed", EXIT_RUNS_FAILED
    for bench, why in ctx.lost:
        notes.add(f"bench '{bench}' stopped: {why}")
    summary = CampaignSummary(
        campaign=plan[0].campaign if plan else "", run_dir=str(ctx.run_dir.resolve()),
        status=status, exit_code=code, started=started, ended=utc_now_iso(), resumed=resuming,
        force=opts.force, benches=benches, runs=runs,
        notes=notes.items + ([f"stopping: {reason}"] if reason else []), stop_reason=reason,
    )
    c = summary.counts()
    ctx.journal.write("campaign_end", status=status, exit_code=code,
                      **{k: c[k] for k in ("complete", "failed", "aborted", "pending", "skipped")},
                      signal=sig.received, reason=reason)
    atomic_write_text(ctx.run_dir / outdir.SUMMARY, json.dumps(summary.as_dict(), indent=2))
    return summary
