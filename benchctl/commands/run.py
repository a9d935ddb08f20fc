"""`benchctl run`: execute a campaign (see docs/automation.md).

Rendering only: :mod:`benchctl.acquire.runner` does the work and calls a reporter. On a TTY the
reporter draws rich progress bars (campaign: runs done/total + ETA; each bench: frames,
bytes/s, sync losses); otherwise it prints one plain, timestamped line per event (no control
codes). ``--json`` prints only the summary JSON on stdout and sends the human text to stderr.
``--log-file`` appends the plain lines to a file in every mode. After a hang-up (SIGHUP: the
terminal or SSH session is gone) writing to it fails; :class:`HangupSafe` then drops the
terminal text and the campaign ends as a SIGTERM would (the log file keeps every line).
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import threading
import time
from pathlib import Path
from typing import IO, Annotated, Any

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.table import Table

from benchctl.acquire.backend import (
    MAX_BACKOFF_CAP_S,
    MAX_BACKOFF_S,
    MAX_RETRIES,
    RetryPolicy,
    RunOutcome,
)
from benchctl.acquire.backend import Progress as RunProgress
from benchctl.acquire.journal import utc_now_iso
from benchctl.acquire.runner import CampaignSummary, RunOptions, run_campaign
from benchctl.campaign.spec import RunSpec
from benchctl.commands.validate import check_report_sections
from benchctl.errors import ConfigError, UserError


class HangupSafe:
    """A text stream whose writes stop (silently) after the first OSError (EIO on a closed
    terminal, EPIPE): the output of a campaign whose terminal hung up must not stop it. Its
    file descriptor is then pointed at /dev/null, so that nothing else (the interpreter's
    last flush) fails on it either."""

    def __init__(self, stream: IO[str]) -> None:
        self.stream = stream
        self.gone = False

    def _hung_up(self) -> None:
        self.gone = True
        with contextlib.suppress(OSError, ValueError, AttributeError):
            null = os.open(os.devnull, os.O_WRONLY)
            os.dup2(null, self.stream.fileno())
            os.close(null)

    def write(self, text: str) -> int:
        if not self.gone:
            try:
                return self.stream.write(text)
            except OSError:
                self._hung_up()
        return len(text)

    def flush(self) -> None:
        if not self.gone:
            try:
                self.stream.flush()
            except OSError:
                self._hung_up()

    def isatty(self) -> bool:
        return not self.gone and self.stream.isatty()

    def fileno(self) -> int:
        return self.stream.fileno()

    @property
    def encoding(self) -> str:
        return getattr(self.stream, "encoding", "utf-8") or "utf-8"


def _run_label(spec: RunSpec | RunOutcome) -> str:
    return f"{spec.index:04d}_{spec.run_id}"


def _one_line(text: str) -> str:
    return " ".join(text.split())


class LineReporter:
    """Plain, line-oriented, timestamped events to a stream (and the log file)."""

    def __init__(self, stream: IO[str] | None, log: IO[str] | None,
                 heartbeat_s: float = 60.0) -> None:
        self.stream = stream
        self.log = log
        self.heartbeat_s = heartbeat_s
        self._last_beat: dict[str, float] = {}
        self.total = 0
        self.finished = 0
        self._lock = threading.Lock()

    def emit(self, text: str, *, to_stream: bool = True) -> None:
        line = f"{utc_now_iso()} {text}"
        with self._lock:
            if to_stream and self.stream is not None:
                print(line, file=self.stream, flush=True)
            if self.log is not None:
                print(line, file=self.log, flush=True)

    def note(self, message: str) -> None:
        self.emit(f"note: {message}")

    def campaign_started(self, total: int, pending: int, benches: list[str]) -> None:
        self.total = total
        self.finished = total - pending
        self.emit(f"campaign: {total} runs, {total - pending} already complete, {pending} to run "
                  f"on {', '.join(benches)}")

    def run_started(self, bench: str, spec: RunSpec, attempt: int, total: int) -> None:
        self._last_beat[bench] = time.monotonic()
        self.emit(f"[{bench}] start {_run_label(spec)} attempt {attempt} (odr {spec.odr_hz:g} Hz, "
                  f"baud {spec.usart_baud}, spi {spec.spi_hz:g} Hz, axis {spec.axis})")

    def run_progress(self, bench: str, spec: RunSpec, progress: RunProgress) -> None:
        """A heartbeat line per bench every ``heartbeat_s`` seconds (0: never), so a piped or
        logged run is never silent for long."""
        if self.heartbeat_s <= 0:
            return
        now = time.monotonic()
        last = self._last_beat.setdefault(bench, now)
        if now - last >= self.heartbeat_s:
            self._last_beat[bench] = now
            self.emit(f"[{bench}] heartbeat {_run_label(spec)} {progress.phase}: frames "
                      f"{progress.frames}/{progress.frames_total}, "
                      f"{progress.bytes_per_s:,.0f} B/s, sync losses {progress.sync_losses}")

    def attempt_failed(
        self, bench: str, spec: RunSpec, attempt: int, reason: str, retry_in_s: float | None
    ) -> None:
        then = "; no further attempt" if retry_in_s is None else f"; retry in {retry_in_s:.1f} s"
        self.emit(f"[{bench}] attempt {attempt} of {_run_label(spec)} failed: {reason}{then}")

    def run_finished(self, outcome: RunOutcome) -> None:
        with self._lock:
            self.finished += 1
            n = self.finished
        extra = ""
        if outcome.frames is not None:
            extra += f" frames={outcome.frames}"
        if outcome.sync_losses is not None:
            extra += f" sync_losses={outcome.sync_losses}"
        if outcome.reason:
            extra += f" reason={outcome.reason!r}"
        self.emit(f"[{outcome.bench}] {outcome.status} {_run_label(outcome)} ({n}/{self.total})"
                  f"{extra} file={outcome.file}")

    def close(self) -> None:
        """Nothing to tear down."""


class RichReporter(LineReporter):
    """Progress bars on a terminal; events also go to the log file as plain lines."""

    def __init__(self, console: Console, log: IO[str] | None) -> None:
        super().__init__(None, log)
        self.console = console
        self.progress = Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[info]}"),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
            console=console,
            transient=False,
        )
        self.campaign_task: TaskID | None = None
        self.bench_tasks: dict[str, TaskID] = {}

    def emit(self, text: str, *, to_stream: bool = True) -> None:
        super().emit(text, to_stream=False)
        if to_stream and not text.startswith("["):
            self.progress.console.print(text, markup=False, highlight=False)

    def campaign_started(self, total: int, pending: int, benches: list[str]) -> None:
        super().campaign_started(total, pending, benches)
        self.progress.start()
        self.campaign_task = self.progress.add_task(
            "campaign", total=total, completed=total - pending, info=""
        )
        for b in benches:
            self.bench_tasks[b] = self.progress.add_task(escape(f"[{b}] idle"), total=None,
                                                         info="")

    def run_started(self, bench: str, spec: RunSpec, attempt: int, total: int) -> None:
        super().run_started(bench, spec, attempt, total)
        tid = self.bench_tasks.get(bench)
        if tid is not None:
            self.progress.reset(tid, total=None,
                                description=escape(f"[{bench}] {_run_label(spec)} #{attempt}"),
                                info="connecting/configuring")

    def run_progress(self, bench: str, spec: RunSpec, progress: RunProgress) -> None:
        tid = self.bench_tasks.get(bench)
        if tid is not None:
            self.progress.update(
                tid, total=progress.frames_total, completed=progress.frames,
                info=f"{progress.phase} {progress.bytes_per_s:,.0f} B/s "
                     f"sync losses {progress.sync_losses}",
            )

    def attempt_failed(
        self, bench: str, spec: RunSpec, attempt: int, reason: str, retry_in_s: float | None
    ) -> None:
        super().attempt_failed(bench, spec, attempt, reason, retry_in_s)
        self.progress.console.print(f"[{bench}] attempt {attempt} failed: {reason}",
                                    markup=False, highlight=False, style="yellow")

    def run_finished(self, outcome: RunOutcome) -> None:
        super().run_finished(outcome)
        if self.campaign_task is not None:
            self.progress.update(self.campaign_task, completed=self.finished)
        tid = self.bench_tasks.get(outcome.bench or "")
        if tid is not None and outcome.frames is not None:
            self.progress.update(tid, completed=outcome.frames, info=outcome.status)
        if outcome.status != "complete":
            self.progress.console.print(f"[{outcome.bench}] {outcome.status} "
                                        f"{_run_label(outcome)}: {outcome.reason}",
                                        markup=False, highlight=False, style="red")

    def close(self) -> None:
        self.progress.stop()


def summary_table(summary: CampaignSummary) -> Table:
    """The end-of-campaign table (one row per run)."""
    t = Table(title=f"{summary.campaign}: {summary.status} ({summary.run_dir})")
    for col in ("run", "bench", "status", "attempts", "frames", "sync losses", "reason"):
        t.add_column(col)
    for r in summary.runs:
        t.add_row(
            _run_label(r), r.bench or "", r.status + (" (earlier)" if r.skipped else ""),
            str(r.attempts or ""), "" if r.frames is None else str(r.frames),
            "" if r.sync_losses is None else str(r.sync_losses), r.reason or "",
        )
    return t


def _summary_lines(summary: CampaignSummary) -> list[str]:
    c = summary.counts()
    stopped = f"; stopped: {summary.stop_reason}" if summary.stop_reason else ""
    lines = [f"summary: {summary.status}: {c['complete']}/{c['total']} complete "
             f"({c['skipped']} earlier), {c['failed']} failed, {c['aborted']} aborted, "
             f"{c['pending']} not run; exit {summary.exit_code}; {summary.run_dir}{stopped}"]
    lines += [f"  {_run_label(r)} {r.status} bench={r.bench} reason={r.reason!r}"
              for r in summary.runs if r.status != "complete"]
    return lines


def _metadata(items: list[str] | None) -> dict[str, str | int | float]:
    """``--md key=value`` items -> metadata (numbers as numbers); ConfigError (exit 2) naming
    the item and what is allowed."""
    from benchctl.campaign.metadata import parse_metadata_args

    try:
        return parse_metadata_args(items or [])
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def register(app: typer.Typer) -> None:
    """Register ``benchctl run``."""

    @app.command("run")
    def run_cmd(
        campaign: Annotated[Path, typer.Argument(help="campaign YAML file")],
        resume_dir: Annotated[
            Path | None,
            typer.Argument(help="with --resume: the run directory (default: latest of this "
                                "campaign)", show_default=False),
        ] = None,
        bench: Annotated[
            list[Path] | None,
            typer.Option("--bench", help="bench config (repeat for several benches in parallel)"),
        ] = None,
        out: Annotated[Path | None, typer.Option("--out", help="output root")] = None,
        resume: Annotated[bool, typer.Option("--resume", help="continue a run directory: "
                                             "`--resume [DIR]`")] = False,
        force: Annotated[bool, typer.Option("--force", help="resume although the campaign "
                                            "or bench config changed (recorded)")] = False,
        fail_fast: Annotated[bool, typer.Option("--fail-fast", help="stop after the first "
                                                "run that fails")] = False,
        json_out: Annotated[bool, typer.Option("--json", help="print only a JSON summary on "
                                               "stdout")] = False,
        log_file: Annotated[Path | None, typer.Option("--log-file", help="append timestamped "
                                                      "log lines here")] = None,
        retries: Annotated[int, typer.Option("--retries", help="extra attempts per failed run "
                                             f"(0..{MAX_RETRIES})")] = 2,
        backoff: Annotated[float, typer.Option("--backoff", help="first retry wait, s (doubles "
                                               f"each attempt; 0..{MAX_BACKOFF_S:g})")] = 1.0,
        backoff_max: Annotated[float, typer.Option("--backoff-max", help="longest retry wait, "
                                                   f"s (0..{MAX_BACKOFF_CAP_S:g})")] = 30.0,
        heartbeat: Annotated[float, typer.Option("--heartbeat", help="when not a terminal: a "
                                                 "progress line every N s (0: none)")] = 60.0,
        wait: Annotated[float, typer.Option("--wait", help="labgrid: wait up to N s for a busy "
                                            "place (through a reservation)")] = 0.0,
        outage_max: Annotated[float, typer.Option("--outage-max", help="labgrid: longest "
                                                  "coordinator outage waited out, s")] = 3600.0,
        md: Annotated[list[str] | None, typer.Option("--md", help="experiment metadata "
                                                     "key=value stored in every run file, over "
                                                     "the campaign's metadata: (repeatable)")
                      ] = None,
    ) -> None:
        """Run a campaign on its bench(es); exit 0 only if every run completed."""
        if resume and resume_dir is not None and campaign.is_dir() and resume_dir.is_file():
            campaign, resume_dir = resume_dir, campaign  # `run --resume DIR CAMPAIGN`
        human: IO[str] = HangupSafe(sys.stderr if json_out else sys.stdout)  # type: ignore[assignment]
        log: IO[str] | None = None
        reporter: LineReporter | None = None
        try:
            if resume_dir is not None and not resume:
                raise ConfigError(f"unexpected argument {resume_dir} (a run directory is only "
                                  "taken after --resume)")
            if log_file is not None:
                try:
                    log = open(log_file, "a", encoding="utf-8")  # noqa: SIM115 (closed below)
                except OSError as exc:
                    raise ConfigError(f"--log-file {log_file}: {exc.strerror}") from exc
            check_report_sections(campaign)  # analysis:/limits: fail now, not after the run
            console = Console(file=human)
            reporter = (
                RichReporter(console, log) if human.isatty()
                else LineReporter(human, log, heartbeat_s=heartbeat)
            )
            opts = RunOptions(
                campaign=campaign, benches=list(bench or []), out=out, resume=resume,
                resume_dir=resume_dir, force=force, fail_fast=fail_fast,
                policy=RetryPolicy(retries=retries, backoff_s=backoff, max_backoff_s=backoff_max),
                wait_s=wait, outage_max_s=outage_max, metadata=_metadata(md),
            )
            try:
                summary = run_campaign(opts, reporter)
            finally:
                reporter.close()
            for line in _summary_lines(summary):
                reporter.emit(line, to_stream=False)
            if human.isatty():
                console.print(summary_table(summary))
            else:
                for line in _summary_lines(summary):
                    print(line, file=human, flush=True)
            if json_out:
                payload: dict[str, Any] = summary.as_dict()
                print(json.dumps(payload, indent=2), file=HangupSafe(sys.stdout), flush=True)
        except Exception as exc:
            if log is not None and reporter is not None:
                reporter.emit(f"error: {_one_line(str(exc))}", to_stream=False)
            if json_out and isinstance(exc, UserError):
                print(json.dumps({"campaign": str(campaign), "status": "error",
                                  "exit_code": exc.exit_code, "error": _one_line(str(exc))}),
                      flush=True)
            raise
        finally:
            if log is not None:
                log.close()
        sys.exit(summary.exit_code)
