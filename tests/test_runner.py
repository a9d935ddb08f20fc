"""The executor with a fake device backend: retries, reconnects, files, journal, resume rules."""

from __future__ import annotations

import json
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from benchctl.acquire.backend import Progress, RetryPolicy
from benchctl.acquire.executor import ExecContext, execute
from benchctl.acquire.journal import Journal, read_journal
from benchctl.acquire.runner import RunOptions, run_campaign
from benchctl.bench.config import BenchConfig, PortConfig
from benchctl.bench.device import HSI_NOTE
from benchctl.campaign.spec import CaptureSpec, RunSpec
from benchctl.errors import (
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_RUNS_FAILED,
    BenchUnavailable,
    ConfigError,
)

FAST = RetryPolicy(retries=2, backoff_s=0.001, factor=2.0, max_backoff_s=0.004)


@dataclass
class Rec:
    spec: RunSpec
    status: str
    error: str | None = None
    decoder: Any = field(default_factory=lambda: SimpleNamespace(frames=10, sync_losses=1))
    retryable: bool = True
    readback: Any = None


class FakeBackend:
    """Script per run id: a list of actions per attempt ("ok", "fail", "raise", "abort",
    "noconnect", "refused", "mismatch"); the last action repeats."""

    def __init__(self, script: dict[str, list[str]] | None = None,
                 on_capture: Callable[[RunSpec], None] | None = None) -> None:
        self.script = script or {}
        self.on_capture = on_capture
        self.wait_for_stop: int | None = None
        self.calls: dict[str, int] = {}
        self.connects = 0
        self.disconnects = 0
        self.captured: list[tuple[str, str]] = []
        self.lock = threading.Lock()

    def _action(self, spec: RunSpec) -> str:
        with self.lock:
            k = self.calls.get(spec.run_id, 0)
            self.calls[spec.run_id] = k + 1
        acts = self.script.get(spec.run_id, ["ok"])
        return acts[min(k, len(acts) - 1)]

    def connect(self, bench: BenchConfig) -> Any:
        with self.lock:
            self.connects += 1
        return SimpleNamespace(bench=bench.name, pending=None)

    def disconnect(self, handle: Any) -> None:
        with self.lock:
            self.disconnects += 1

    def capture(self, handle: Any, spec: RunSpec, bench: BenchConfig,
                progress: Callable[[Progress], None], should_stop: Callable[[], bool]) -> Rec:
        act = self._action(spec)
        with self.lock:
            self.captured.append((bench.name, spec.run_id))
        if self.on_capture:
            self.on_capture(spec)
        if self.wait_for_stop == spec.index:  # a signal is handled by the main thread soon
            deadline = time.monotonic() + 5
            while not should_stop() and time.monotonic() < deadline:
                time.sleep(0.01)
        progress(Progress(5, 10, 30.0, 0))
        if act == "raise":
            raise OSError("port vanished")
        if act == "noconnect":
            raise BenchUnavailable("cannot open port sim://x: gone")
        if act == "refused":
            raise ConfigError("usart_baud 900: BRR out of range")
        if act == "abort" or should_stop():
            return Rec(spec, "aborted", "stopped")
        if act == "fail":
            return Rec(spec, "failed", "DeviceTimeout: no reply")
        if act == "mismatch":
            return Rec(spec, "failed", "REG 0x2C = 0x0A, expected 0x0F", retryable=False)
        if act == "hsi":  # the MCU said STAT? CLK=HSI: the read-back carries the warning
            return Rec(spec, "complete", readback=SimpleNamespace(notes=[HSI_NOTE]))
        return Rec(spec, "complete")

    def failed_record(self, spec: RunSpec, bench: BenchConfig, reason: str) -> Rec:
        return Rec(spec, "failed", reason, SimpleNamespace(frames=0, sync_losses=0))

    def write(self, path: Path, record: Rec, context: dict[str, Any], bench: BenchConfig) -> Path:
        tmp = path.with_name(path.name + ".partial")
        tmp.write_text(json.dumps({"status": record.status, "run_id": record.spec.run_id,
                                   "error": record.error, "bench": bench.name,
                                   "context": context}))
        os.replace(tmp, path)
        return path

    def verify_complete(self, path: Path, spec: RunSpec) -> str | None:
        try:
            doc = json.loads(path.read_text())
        except (OSError, ValueError):
            return "unreadable"
        if doc.get("status") != "complete":
            return f"status {doc.get('status')}"
        return None if doc.get("run_id") == spec.run_id else f"holds run {doc.get('run_id')}"


class Events:
    """A reporter that records everything."""

    def __init__(self) -> None:
        self.items: list[tuple[str, Any]] = []

    def note(self, message: str) -> None:
        self.items.append(("note", message))

    def campaign_started(self, total: int, pending: int, benches: list[str]) -> None:
        self.items.append(("campaign", (total, pending, benches)))

    def run_started(self, bench: str, spec: RunSpec, attempt: int, total: int) -> None:
        self.items.append(("start", (bench, spec.run_id, attempt)))

    def run_progress(self, bench: str, spec: RunSpec, progress: Progress) -> None:
        self.items.append(("progress", progress.frames))

    def attempt_failed(self, bench: str, spec: RunSpec, attempt: int, reason: str,
                       retry_in_s: float | None) -> None:
        self.items.append(("attempt_failed", (spec.run_id, attempt, reason, retry_in_s)))

    def run_finished(self, outcome: Any) -> None:
        self.items.append(("finished", outcome))

    def notes(self) -> list[str]:
        return [m for k, m in self.items if k == "note"]


def _specs(n: int) -> list[RunSpec]:
    return [RunSpec(run_id=f"r{i:02d}", campaign="c", index=i, odr_hz=100, spi_hz=2.25e6,
                    usart_baud=115200, axis="x", capture=CaptureSpec(frames=10))
            for i in range(n)]


def _bench(name: str) -> BenchConfig:
    return BenchConfig(name=name, port=PortConfig(url=f"sim://{name}"))


def _ctx(tmp_path: Path, backend: FakeBackend, *, policy: RetryPolicy = FAST,
         fail_fast: bool = False, total: int = 3) -> ExecContext:
    (tmp_path / "runs").mkdir(exist_ok=True)
    return ExecContext(run_dir=tmp_path, journal=Journal(tmp_path / "journal.jsonl"),
                       backend=backend, policy=policy, reporter=Events(),
                       stop=threading.Event(), fail_fast=fail_fast, total=total)


def test_retry_policy_is_exponential_with_cap() -> None:
    p = RetryPolicy(retries=5, backoff_s=0.5, factor=2.0, max_backoff_s=3.0)
    assert [p.delay_s(k) for k in (1, 2, 3, 4, 5)] == [0.5, 1.0, 2.0, 3.0, 3.0]


def test_all_complete_files_and_journal(tmp_path: Path) -> None:
    be = FakeBackend()
    ctx = _ctx(tmp_path, be)
    out = execute(ctx, _specs(3), [(_bench("a"), be.connect(_bench("a")))])
    assert [o.status for o in out.values()] == ["complete"] * 3
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == [
        "0000_r00.h5", "0001_r01.h5", "0002_r02.h5"]
    events = read_journal(tmp_path / "journal.jsonl")
    assert [e["event"] for e in events] == ["run_start", "run_complete"] * 3
    assert all(len(e["file_sha256"]) == 64 for e in events if e["event"] == "run_complete")
    assert out["r00"].frames == 10 and out["r00"].sync_losses == 1 and out["r00"].bench == "a"
    ctx_saved = json.loads((tmp_path / "runs" / "0000_r00.h5").read_text())["context"]
    assert ctx_saved["bench_name"] == "a" and ctx_saved["attempt"] == 1


def test_a_device_warning_reaches_the_console_not_only_the_run_file(tmp_path: Path) -> None:
    """Issue 23 item 8: a run whose MCU is on its HSI (and passes its clock check) is said on
    the console while the campaign runs; before, the warning was only in the run file."""
    be = FakeBackend({"r01": ["hsi"]})
    ctx = _ctx(tmp_path, be)
    out = execute(ctx, _specs(3), [(_bench("a"), be.connect(_bench("a")))])
    assert [o.status for o in out.values()] == ["complete"] * 3
    notes = ctx.reporter.notes()  # type: ignore[attr-defined]
    assert notes == [f"[a] run r01: {HSI_NOTE}"]


def test_failed_attempt_then_success_reconnects_and_keeps_the_failed_file(tmp_path: Path) -> None:
    be = FakeBackend({"r01": ["fail", "raise", "ok"]})
    ctx = _ctx(tmp_path, be)
    out = execute(ctx, _specs(3), [(_bench("a"), be.connect(_bench("a")))])
    assert out["r01"].status == "complete" and out["r01"].attempts == 3
    names = sorted(p.name for p in (tmp_path / "runs").iterdir())
    assert names == ["0000_r00.h5", "0001_r01.attempt1.failed.h5",
                     "0001_r01.attempt2.failed.h5", "0001_r01.h5", "0002_r02.h5"]
    assert be.connects == 3  # initial + one reconnect after each failed attempt
    raised = json.loads((tmp_path / "runs" / "0001_r01.attempt2.failed.h5").read_text())
    assert raised["status"] == "failed" and raised["error"] == "OSError: port vanished"
    failed = [x for k, x in ctx.reporter.items if k == "attempt_failed"]  # type: ignore[attr-defined]
    assert [(f[1], f[3]) for f in failed] == [(1, 0.001), (2, 0.002)]
    kinds = [e["event"] for e in read_journal(tmp_path / "journal.jsonl")]
    assert kinds.count("run_attempt_failed") == 2 and kinds.count("run_complete") == 3


def test_permanent_failure_is_recorded_and_the_campaign_goes_on(tmp_path: Path) -> None:
    be = FakeBackend({"r00": ["noconnect"]})
    ctx = _ctx(tmp_path, be)
    out = execute(ctx, _specs(3), [(_bench("a"), be.connect(_bench("a")))])
    assert out["r00"].status == "failed" and out["r00"].attempts == 3
    assert "BenchUnavailable: cannot open port" in (out["r00"].reason or "")
    assert out["r01"].status == out["r02"].status == "complete"
    failed = [e for e in read_journal(tmp_path / "journal.jsonl") if e["event"] == "run_failed"]
    assert failed[0]["attempts"] == 3 and failed[0]["file"] == "runs/0000_r00.attempt3.failed.h5"
    assert not (tmp_path / "runs" / "0000_r00.h5").exists()


@pytest.mark.parametrize("action", ["refused", "mismatch"])
def test_settings_the_bench_refuses_are_not_retried(tmp_path: Path, action: str) -> None:
    be = FakeBackend({"r00": [action, "ok"]})
    ctx = _ctx(tmp_path, be)
    out = execute(ctx, _specs(2), [(_bench("a"), be.connect(_bench("a")))])
    assert out["r00"].status == "failed" and out["r00"].attempts == 1
    assert out["r00"].reason == {"refused": "usart_baud 900: BRR out of range",
                                 "mismatch": "REG 0x2C = 0x0A, expected 0x0F"}[action]
    assert be.calls["r00"] == 1 and out["r01"].status == "complete"
    ev = [e for e in read_journal(tmp_path / "journal.jsonl") if e["run_id"] == "r00"]
    assert [e["event"] for e in ev] == ["run_start", "run_attempt_failed", "run_failed"]
    assert ev[1]["retry_in_s"] is None


def test_fail_fast_stops_picking_runs(tmp_path: Path) -> None:
    be = FakeBackend({"r00": ["fail"]})
    ctx = _ctx(tmp_path, be, fail_fast=True,
               policy=RetryPolicy(retries=0, backoff_s=0.0))
    out = execute(ctx, _specs(3), [(_bench("a"), be.connect(_bench("a")))])
    assert list(out) == ["r00"] and out["r00"].status == "failed" and out["r00"].attempts == 1


def test_stop_aborts_the_run_in_flight_and_starts_no_other(tmp_path: Path) -> None:
    be = FakeBackend()
    ctx = _ctx(tmp_path, be)
    be.on_capture = lambda spec: ctx.stop.set() if spec.index == 1 else None
    out = execute(ctx, _specs(3), [(_bench("a"), be.connect(_bench("a")))])
    assert out["r00"].status == "complete" and out["r01"].status == "aborted"
    assert "r02" not in out
    assert (tmp_path / "runs" / "0001_r01.attempt1.aborted.h5").exists()
    assert not (tmp_path / "runs" / "0001_r01.h5").exists()
    assert read_journal(tmp_path / "journal.jsonl")[-1]["event"] == "run_aborted"


def test_attempt_numbers_continue_over_existing_files(tmp_path: Path) -> None:
    be = FakeBackend({"r00": ["fail", "ok"]})
    ctx = _ctx(tmp_path, be)
    (tmp_path / "runs" / "0000_r00.attempt4.failed.h5").write_text("old")
    execute(ctx, _specs(1), [(_bench("a"), be.connect(_bench("a")))])
    assert (tmp_path / "runs" / "0000_r00.attempt4.failed.h5").read_text() == "old"
    assert (tmp_path / "runs" / "0000_r00.attempt5.failed.h5").exists()
    assert json.loads((tmp_path / "runs" / "0000_r00.h5").read_text())["context"]["attempt"] == 6


def test_several_benches_share_the_queue(tmp_path: Path) -> None:
    be = FakeBackend()
    ctx = _ctx(tmp_path, be, total=8)
    benches = [_bench("a"), _bench("b")]
    gate = threading.Barrier(2, timeout=5)
    be.on_capture = lambda spec: gate.wait() if spec.index < 2 else None  # both start at once
    out = execute(ctx, _specs(8), [(b, be.connect(b)) for b in benches])
    assert all(o.status == "complete" for o in out.values()) and len(out) == 8
    assert {o.bench for o in out.values()} == {"a", "b"}
    assert {be.captured[0][1], be.captured[1][1]} == {"r00", "r01"}  # plan order


# ---------------------------------------------------------------- run_campaign (fake backend)

CAMPAIGN = """\
name: fake
sweep:
  odr_hz: [100, 200]
  usart_baud: 115200
  axis: [x]
repeats: 2
capture:
  frames: 30
"""


@pytest.fixture()
def camp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("BENCHCTL_LOCK_DIR", str(tmp_path / "locks"))
    p = tmp_path / "c.yaml"
    p.write_text(CAMPAIGN)
    return p


def _run(camp: Path, tmp_path: Path, be: FakeBackend, **kw: Any) -> Any:
    opts = RunOptions(campaign=camp, out=tmp_path / "out", policy=FAST, **kw)
    return run_campaign(opts, Events(), backend_factory=lambda cc: be)


def test_campaign_layout_summary_and_exit_codes(camp: Path, tmp_path: Path) -> None:
    s = _run(camp, tmp_path, FakeBackend())
    assert s.exit_code == EXIT_OK and s.status == "complete" and len(s.runs) == 4
    d = Path(s.run_dir)
    assert d.parent == tmp_path / "out" / "fake" and (d.parent / "latest").resolve() == d.resolve()
    assert (d / "campaign.yaml").read_text() == CAMPAIGN and (d / "bench-sim.yaml").exists()
    assert json.loads((d / "summary.json").read_text())["counts"]["complete"] == 4
    kinds = [e["event"] for e in read_journal(d / "journal.jsonl")]
    assert kinds[0] == "campaign_start" and kinds[-1] == "campaign_end"
    start = read_journal(d / "journal.jsonl")[0]
    assert len(start["campaign_sha256"]) == 64 and set(start["benches"]) == {"sim"}

    bad = {s.runs[1].run_id: ["fail"]}
    s2 = _run(camp, tmp_path, FakeBackend(bad))
    assert s2.exit_code == EXIT_RUNS_FAILED and s2.status == "failed"
    assert [r.status for r in s2.runs] == ["complete", "failed", "complete", "complete"]


def test_resume_skips_complete_reruns_failed_and_trusts_files(camp: Path, tmp_path: Path) -> None:
    first = _run(camp, tmp_path, FakeBackend())
    ids = [r.run_id for r in first.runs]
    d = Path(first.run_dir)
    runs = d / "runs"
    # run 1: failed earlier -> remove its complete file; run 2: file complete but journal lost it
    complete_1 = runs / f"0001_{ids[1]}.h5"
    complete_1.unlink()
    lines = [ln for ln in (d / "journal.jsonl").read_text().splitlines()
             if not (ids[2] in ln and "run_complete" in ln)]
    (d / "journal.jsonl").write_text("\n".join(lines) + "\n")
    (runs / f".0003_{ids[3]}.h5.partial").write_text("junk")  # killed mid-write (store name)
    before = {p.name: p.read_bytes() for p in runs.iterdir() if p.name.endswith(".h5")}
    be = FakeBackend()
    s = _run(camp, tmp_path, be, resume=True)
    assert s.exit_code == EXIT_OK and Path(s.run_dir) == d.resolve()
    assert [c[1] for c in be.captured] == [ids[1]]
    assert [r.skipped for r in s.runs] == [True, False, True, True]
    for name, data in before.items():
        assert (runs / name).read_bytes() == data
    assert not (runs / f".0003_{ids[3]}.h5.partial").exists()
    notes = " ".join(s.notes)
    assert "journal says complete but" in notes and "trusting the file" in notes
    assert "removed unfinished temporary file" in notes
    starts = [e for e in read_journal(d / "journal.jsonl") if e["event"] == "campaign_start"]
    assert len(starts) == 2 and starts[1]["resume"] is True


def test_resume_refuses_changed_campaign_unless_forced(camp: Path, tmp_path: Path) -> None:
    first = _run(camp, tmp_path, FakeBackend({}))
    camp.write_text(CAMPAIGN.replace("frames: 30", "frames: 31"))
    with pytest.raises(ConfigError, match="campaign text changed") as info:
        _run(camp, tmp_path, FakeBackend(), resume=True)
    assert "--force" in str(info.value) and "\n" not in str(info.value)
    camp.write_text(CAMPAIGN.replace("frames: 30", "frames: 31"))
    be = FakeBackend()
    s = _run(camp, tmp_path, be, resume=True, force=True)
    assert s.exit_code == EXIT_OK and Path(s.run_dir) == Path(first.run_dir).resolve()
    start = [e for e in read_journal(Path(s.run_dir) / "journal.jsonl")
             if e["event"] == "campaign_start"][-1]
    assert start["force"] is True and "campaign text changed" in start["changes"][0]


def test_resume_without_previous_run_starts_the_campaign(camp: Path, tmp_path: Path) -> None:
    # issue 11 item 15: nothing to resume -> start it and say so; an explicit DIR must exist
    s = _run(camp, tmp_path, FakeBackend(), resume=True)
    assert s.exit_code == EXIT_OK and not s.resumed
    assert any("nothing to resume" in n for n in s.notes)
    with pytest.raises(ConfigError, match="no such directory"):
        _run(camp, tmp_path, FakeBackend(), resume=True, resume_dir=tmp_path / "nope")


def test_interrupt_gives_130_and_aborted_run(camp: Path, tmp_path: Path) -> None:
    import signal

    def on_capture(spec: RunSpec) -> None:
        if spec.index == 1:
            os.kill(os.getpid(), signal.SIGTERM)  # handled: sets the stop event

    be = FakeBackend(on_capture=on_capture)
    be.wait_for_stop = 1
    s = _run(camp, tmp_path, be)
    assert s.exit_code == EXIT_INTERRUPTED and s.status == "interrupted"
    assert [r.status for r in s.runs] == ["complete", "aborted", "pending", "pending"]
    end = read_journal(Path(s.run_dir) / "journal.jsonl")[-1]
    assert end["event"] == "campaign_end" and end["signal"] == "SIGTERM"
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # handler restored


def test_resume_refuses_changed_bench_config_and_takes_an_explicit_dir(
    camp: Path, tmp_path: Path
) -> None:
    bench = tmp_path / "b.yaml"
    bench.write_text('name: b1\nport:\n  url: "sim://x"\n  timeout_s: 0.5\n')
    first = _run(camp, tmp_path, FakeBackend(), benches=[bench])
    bench.write_text('# comments do not count\nname: b1\nport:\n  url: "sim://x"\n'
                     '  timeout_s: 0.5\n')
    again = _run(camp, tmp_path, FakeBackend(), benches=[bench], resume=True,
                 resume_dir=Path(first.run_dir))
    assert again.exit_code == EXIT_OK and again.run_dir == first.run_dir
    assert all(r.skipped for r in again.runs)
    bench.write_text('name: b1\nport:\n  url: "sim://x"\n  timeout_s: 0.7\n')
    with pytest.raises(ConfigError, match="bench config 'b1' changed"):
        _run(camp, tmp_path, FakeBackend(), benches=[bench], resume=True,
             resume_dir=tmp_path / "out" / "fake")


def test_resume_of_a_dir_killed_before_its_first_event(camp: Path, tmp_path: Path) -> None:
    first = _run(camp, tmp_path, FakeBackend())
    d = Path(first.run_dir)
    (d / "journal.jsonl").write_text("")  # as if killed right after creating the dir
    for p in (d / "runs").iterdir():
        p.unlink()
    camp.write_text(CAMPAIGN.replace("frames: 30", "frames: 32"))
    with pytest.raises(ConfigError, match="differs from the copy"):
        _run(camp, tmp_path, FakeBackend(), resume=True)
    camp.write_text(CAMPAIGN)
    s = _run(camp, tmp_path, FakeBackend(), resume=True)
    assert s.exit_code == EXIT_OK and not any(r.skipped for r in s.runs)
