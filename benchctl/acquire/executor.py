"""The one executor: runs a plan of RunSpecs on one or more benches.

:func:`execute` is the engine: one worker thread per bench pulls RunSpecs from a shared queue
(plan order), captures each with per-run retries (exponential backoff with a cap, reconnect
between attempts), writes every attempt's run file and journals every step. The device-facing
parts come in through a :class:`benchctl.acquire.backend.Backend`.

Disk space (:mod:`benchctl.acquire.space`): before a run starts its expected file size, and
before a record is written its exact upper bound, must fit into the free space (plus a reserve
for the journal and summary). When it does not, or a write fails, no further run starts
(``ExecContext.halted``), the run in question is recorded as failed (nothing half-written), and
the campaign ends with exit 1.

Benches whose availability is watched (``ExecContext.watches``: a labgrid place,
:class:`benchctl.bench.labgrid.watch.PlaceWatch`) are asked after each failed attempt whether the
lab caused it: an outage that ended is retried without counting the attempt, a place that
went to somebody else (:class:`~benchctl.bench.labgrid.watch.BenchLost`) ends that bench's worker
with its run put back in the queue for the other benches (``ExecContext.lost``: the campaign
then stops resumably), and before a counted retry the bench's board is power-cycled when it
can be.
"""

from __future__ import annotations

import contextlib
import queue
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from benchctl.acquire import outdir
from benchctl.acquire.backend import (
    Backend,
    Reporter,
    RetryPolicy,
    RunOutcome,
    record_numbers,
    record_status,
    sha256_file,
)
from benchctl.acquire.journal import Journal
from benchctl.acquire.space import SpaceGuard, estimate_run_bytes, record_bytes
from benchctl.bench.config import BenchConfig
from benchctl.bench.labgrid.watch import BenchLost
from benchctl.campaign.spec import RunSpec
from benchctl.errors import ConfigError


class BenchWatch(Protocol):
    """What the executor asks about a bench's lab (a
    :class:`~benchctl.bench.labgrid.watch.PlaceWatch`)."""

    def after_failure(self) -> bool:
        """True: the lab caused the failure and is back (retry, attempt not counted)."""
        ...

    def power_cycle(self) -> bool:
        """Power-cycle the bench's board if possible; True if done."""
        ...


@dataclass
class ExecContext:
    """Everything the workers share."""

    run_dir: Path
    journal: Journal
    backend: Backend
    policy: RetryPolicy
    reporter: Reporter
    stop: threading.Event
    fail_fast: bool
    total: int
    extra: dict[str, Any] = field(default_factory=dict)  # into every run file's context
    #: bench name -> more context for that bench's run files (e.g. its labgrid place)
    bench_extra: dict[str, dict[str, Any]] = field(default_factory=dict)
    failed_flag: threading.Event = field(default_factory=threading.Event)
    width: int = outdir.INDEX_WIDTH  # digits of the index in file names
    space: SpaceGuard | None = None  # None: no free-space checks
    context_bytes: int = 0  # campaign text + bench JSON stored in every run file, bytes
    #: why the stop event was set (e.g. "interrupted by SIGTERM"), for aborted files' ``error``
    why_stopped: Callable[[], str | None] = lambda: None
    #: ``<index>_<run_id>`` -> highest attempt number already on disk (None: list the folder
    #: per run); kept up to date by the workers
    attempts: dict[str, int] | None = None
    halted: threading.Event = field(default_factory=threading.Event)
    halt_reason: list[str] = field(default_factory=list)
    #: bench name -> its lab watch (labgrid benches only)
    watches: dict[str, BenchWatch] = field(default_factory=dict)
    #: (bench name, why) of each bench that was lost (its place went to somebody else)
    lost: list[tuple[str, str]] = field(default_factory=list)
    _halt_lock: threading.Lock = field(default_factory=threading.Lock)

    def halt(self, reason: str) -> None:
        """Start no further run (disk full, write failure); the first reason is kept."""
        with self._halt_lock:
            first = not self.halt_reason
            if first:
                self.halt_reason.append(reason)
            self.halted.set()
        if first:
            msg = f"stopping: {reason}; no further run starts"
            self.reporter.note(msg)
            self.journal.write("note", message=msg)


#: Attempts of one run that a lab outage may cost without being counted as failures.
MAX_OUTAGES_PER_RUN = 20


class _WriteFailed(Exception):
    """The record could not be written (the campaign is halted)."""


class _Worker:
    """One bench: keeps its port open across runs, reopens it after a failed attempt."""

    def __init__(self, ctx: ExecContext, bench: BenchConfig, handle: Any) -> None:
        self.ctx = ctx
        self.bench = bench
        self.handle = handle

    def _disconnect(self) -> None:
        if self.handle is not None:
            self.ctx.backend.disconnect(self.handle)
            self.handle = None

    def _may_start(self) -> bool:
        ctx = self.ctx
        return not (ctx.stop.is_set() or ctx.halted.is_set()
                    or (ctx.fail_fast and ctx.failed_flag.is_set()))

    def serve(self, work: queue.Queue[RunSpec], outcomes: dict[str, RunOutcome]) -> None:
        ctx = self.ctx
        try:
            while self._may_start():
                try:
                    spec = work.get_nowait()
                except queue.Empty:
                    break
                if ctx.space is not None:
                    why = ctx.space.shortfall(estimate_run_bytes(spec, self.bench,
                                                                 ctx.context_bytes))
                    if why is not None:
                        ctx.halt(f"{why} (run {spec.index} {spec.run_id} not started)")
                        break
                try:
                    out = self.run_one(spec)
                except BenchLost as exc:  # nothing more on this bench; the run goes back
                    work.put(spec)
                    ctx.lost.append((self.bench.name, str(exc)))
                    ctx.journal.write("bench_lost", bench=self.bench.name, reason=str(exc),
                                      requeued=spec.run_id)
                    ctx.reporter.note(f"stopping bench '{self.bench.name}': {exc}; run "
                                      f"{spec.index} {spec.run_id} goes back to the queue")
                    break
                outcomes[spec.run_id] = out
                ctx.reporter.run_finished(out)
                if out.status == "failed":
                    ctx.failed_flag.set()
        finally:
            self._disconnect()

    def _write(self, spec: RunSpec, record: Any, name: str, attempt: int) -> tuple[str, str]:
        """Write one attempt's file; raises _WriteFailed (campaign halted) if it cannot."""
        ctx = self.ctx
        path = ctx.run_dir / outdir.RUNS / name
        if path.exists():  # never overwrite a file: names are fresh by construction
            raise FileExistsError(f"refusing to overwrite {path}")
        context = {**ctx.extra, **ctx.bench_extra.get(self.bench.name, {}),
                   "bench_name": self.bench.name, "attempt": attempt,
                   "retries_allowed": ctx.policy.retries}
        hold = (ctx.space.hold(record_bytes(record, ctx.context_bytes))
                if ctx.space is not None else contextlib.nullcontext())
        try:
            with hold:
                ctx.backend.write(path, record, context, self.bench)
        except OSError as exc:  # DiskFull (an OSError), ENOSPC/EDQUOT/EFBIG, EIO …
            why = " ".join(str(exc).split()) or type(exc).__name__
            ctx.halt(f"cannot write {outdir.RUNS}/{name}: {why}")
            raise _WriteFailed(f"captured but not written ({why})") from exc
        return f"{outdir.RUNS}/{name}", sha256_file(path)

    def run_one(self, spec: RunSpec) -> RunOutcome:
        """All attempts of one run; returns its final outcome (journalled)."""
        ctx = self.ctx
        name = self.bench.name
        w = ctx.width
        runs_dir = ctx.run_dir / outdir.RUNS
        key = f"{spec.index:0{w}d}_{spec.run_id}"
        if ctx.attempts is None:
            first_attempt = outdir.next_attempt_number(runs_dir, spec, w)
        else:
            first_attempt = ctx.attempts.get(key, 0) + 1
        t0 = time.monotonic()
        reason = "not started"
        last_file: str | None = None
        tries = ctx.policy.retries + 1
        ids = {"run_id": spec.run_id, "index": spec.index, "bench": name}
        watch = ctx.watches.get(name)
        i = 0  # counted (failed) attempts so far
        outages = 0  # attempts not counted: the lab was away
        attempt = first_attempt - 1
        while i < tries:
            attempt += 1
            lost: BenchLost | None = None
            if ctx.attempts is not None:
                ctx.attempts[key] = attempt
            ctx.journal.write("run_start", **ids, attempt=attempt)
            ctx.reporter.run_started(name, spec, attempt, ctx.total)
            retryable = True
            try:
                if self.handle is None:
                    self.handle = ctx.backend.connect(self.bench)
                record = ctx.backend.capture(
                    self.handle, spec, self.bench,
                    lambda p, s=spec: ctx.reporter.run_progress(name, s, p),
                    ctx.stop.is_set,
                )
            except ConfigError as exc:  # the device refused the settings: retrying won't help
                record = ctx.backend.failed_record(spec, self.bench, str(exc))
                retryable = False
            except Exception as exc:  # port lost, timeout, protocol garbage…
                detail = " ".join(str(exc).split()) or "no detail"
                record = ctx.backend.failed_record(
                    spec, self.bench, f"{type(exc).__name__}: {detail}"
                )
            status = record_status(record)
            nums = record_numbers(record)
            for msg in getattr(getattr(record, "readback", None), "notes", None) or ():
                ctx.reporter.note(f"[{name}] run {spec.run_id}: {msg}")  # e.g. CLK=HSI
            if getattr(record, "retryable", True) is False:  # e.g. ERR 101/102, read-back mismatch
                retryable = False
            kind = "complete" if status == "complete" else (
                "aborted" if status == "aborted" or ctx.stop.is_set() else "failed")
            lab_away = False
            if kind == "failed" and watch is not None:
                self._disconnect()
                try:
                    lab_away = watch.after_failure()  # blocks while the lab is away
                except BenchLost as exc:
                    with contextlib.suppress(AttributeError):
                        record.error = f"{getattr(record, 'error', None) or status}; {exc}"
                    kind, lost = "aborted", exc
                if ctx.stop.is_set():
                    kind = "aborted"
                outages += int(lab_away)
                lab_away = lab_away and outages <= MAX_OUTAGES_PER_RUN
            if kind == "aborted" and not getattr(record, "error", None):
                with contextlib.suppress(AttributeError):
                    record.error = ctx.why_stopped() or "stopped before the run finished"
            fname = (outdir.run_file_name(spec, w) if kind == "complete"
                     else outdir.attempt_file_name(spec, attempt, kind, w))
            reason = str(getattr(record, "error", None) or status)
            try:
                rel, digest = self._write(spec, record, fname, attempt)
            except _WriteFailed as exc:  # nothing half-written; the campaign is halted
                rel = digest = None
                retryable = False
                reason = str(exc) if kind == "complete" else f"{reason}; {exc}"
                if kind == "complete":
                    kind = "failed"
            if kind == "complete":
                ctx.journal.write("run_complete", **ids, attempt=attempt, file=rel,
                                  file_sha256=digest, **nums)
                return RunOutcome(spec.index, spec.run_id, "complete", name, i + 1, rel, None,
                                  nums["frames"], nums["sync_losses"], time.monotonic() - t0)
            if kind == "aborted":
                ctx.journal.write("run_aborted", **ids, attempt=attempt, reason=reason, file=rel)
                self._disconnect()
                if lost is not None:
                    raise lost
                return RunOutcome(spec.index, spec.run_id, "aborted", name, i + 1, rel, reason,
                                  nums["frames"], nums["sync_losses"], time.monotonic() - t0)
            last_file = rel or last_file
            self._disconnect()  # reconnect before the next attempt
            if lab_away and not ctx.halted.is_set():  # the lab's outage, not the run's failure
                ctx.journal.write("run_attempt_failed", **ids, attempt=attempt, reason=reason,
                                  file=rel, file_sha256=digest, retry_in_s=0.0, counted=False)
                ctx.reporter.attempt_failed(name, spec, attempt, f"{reason} (lab outage: not "
                                            "counted)", 0.0)
                continue
            i += 1
            more = retryable and i < tries and not ctx.halted.is_set()
            delay = ctx.policy.delay_s(i) if more else None
            ctx.journal.write("run_attempt_failed", **ids, attempt=attempt, reason=reason,
                              file=rel, file_sha256=digest, retry_in_s=delay)
            ctx.reporter.attempt_failed(name, spec, attempt, reason, delay)
            if not more:
                break
            if watch is not None:
                watch.power_cycle()
            if ctx.stop.wait(delay or 0.0):
                break
        if ctx.stop.is_set():  # interrupted while waiting to retry
            reason = f"interrupted before retrying (last attempt: {reason})"
            ctx.journal.write("run_aborted", **ids, attempt=attempt, reason=reason,
                              file=last_file)
            return RunOutcome(spec.index, spec.run_id, "aborted", name, i, last_file,
                              reason, None, None, time.monotonic() - t0)
        ctx.journal.write("run_failed", **ids, attempts=i, reason=reason, file=last_file)
        return RunOutcome(spec.index, spec.run_id, "failed", name, i, last_file, reason,
                          None, None, time.monotonic() - t0)


def execute(
    ctx: ExecContext,
    pending: Sequence[RunSpec],
    benches: Sequence[tuple[BenchConfig, Any]],
    *,
    poll: Callable[[], None] | None = None,
) -> dict[str, RunOutcome]:
    """Run *pending* (plan order) over ``(bench, open handle)`` pairs; one thread per bench.

    Returns run_id → outcome for every run that was started. The calling (main) thread keeps
    waking up (every 0.1 s, calling *poll*) so that signal handlers can set ``ctx.stop``.
    """
    work: queue.Queue[RunSpec] = queue.Queue()
    for spec in pending:
        work.put(spec)
    outcomes: dict[str, RunOutcome] = {}
    errors: list[BaseException] = []

    def target(w: _Worker) -> None:
        try:
            w.serve(work, outcomes)
        except BaseException as exc:  # a bug: stop the others, re-raise below
            errors.append(exc)
            ctx.stop.set()

    threads = [
        threading.Thread(target=target, args=(_Worker(ctx, b, h),), name=f"bench-{b.name}",
                         daemon=True)
        for b, h in benches
    ]
    for t in threads:
        t.start()
    for t in threads:
        while t.is_alive():
            t.join(0.1)
            if poll is not None:
                poll()
    if errors:
        raise errors[0]
    return outcomes
