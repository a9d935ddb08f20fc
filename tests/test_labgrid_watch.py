"""The labgrid pieces that need no lab, in-process and fast: what the executor does with a
bench's lab watch (an outage is not a counted attempt, a lost place puts its run back and
stops that bench, a counted retry power-cycles first), SIGHUP handled like SIGTERM, a
quick coordinator restart told apart from a kick by the place's ``changed`` stamp, and the
private event-loop thread ("benchctl-labgrid") gone after :func:`shutdown`.

The lab itself (coordinator, exporters, ser2net) is in tests/test_labgrid*.py.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from test_runner import FAST, FakeBackend, _bench, _ctx, _specs

from benchctl.acquire.backend import RetryPolicy
from benchctl.acquire.executor import execute
from benchctl.acquire.journal import read_journal
from benchctl.bench.labgrid.watch import BenchLost

REPO = Path(__file__).resolve().parents[1]


class ScriptedWatch:
    """A lab watch answering from a script: "away" (the lab was away and is back: True),
    "own" (the bench's own failure: False), "lost" (BenchLost); the last entry repeats."""

    def __init__(self, script: list[str]) -> None:
        self.script = script
        self.asked = 0
        self.cycles = 0
        self.order: list[str] = []

    def after_failure(self) -> bool:
        act = self.script[min(self.asked, len(self.script) - 1)]
        self.asked += 1
        self.order.append(f"after_failure:{act}")
        if act == "lost":
            raise BenchLost("labgrid place 'p' was taken away: acquired by h/alice")
        return act == "away"

    def power_cycle(self) -> bool:
        self.cycles += 1
        self.order.append("power_cycle")
        return True


def test_an_outage_is_not_a_counted_attempt(tmp_path: Path) -> None:
    # three outages in a row, then the run completes: with --retries 0 it must not fail
    be = FakeBackend({"r00": ["raise", "raise", "raise", "ok"]})
    ctx = _ctx(tmp_path, be, policy=RetryPolicy(retries=0, backoff_s=0.0), total=1)
    watch = ScriptedWatch(["away"])
    ctx.watches["a"] = watch
    out = execute(ctx, _specs(1), [(_bench("a"), be.connect(_bench("a")))])
    assert out["r00"].status == "complete" and out["r00"].attempts == 1
    events = read_journal(tmp_path / "journal.jsonl")
    failed = [e for e in events if e["event"] == "run_attempt_failed"]
    assert [e["attempt"] for e in failed] == [1, 2, 3]
    assert all(e["counted"] is False for e in failed)
    assert "run_failed" not in [e["event"] for e in events]
    assert watch.asked == 3 and watch.cycles == 0  # an outage is no reason to power-cycle


def test_the_bench_own_failure_is_counted_and_power_cycled_before_the_retry(
        tmp_path: Path) -> None:
    be = FakeBackend({"r00": ["fail", "fail", "fail"]})
    ctx = _ctx(tmp_path, be, policy=FAST, total=1)
    watch = ScriptedWatch(["own"])
    ctx.watches["a"] = watch
    out = execute(ctx, _specs(1), [(_bench("a"), be.connect(_bench("a")))])
    assert out["r00"].status == "failed" and out["r00"].attempts == 3
    # asked after each failure; power-cycled before each of the 2 retries, not after the last
    assert watch.order == ["after_failure:own", "power_cycle"] * 2 + ["after_failure:own"]
    events = read_journal(tmp_path / "journal.jsonl")
    assert [e.get("counted", True) for e in events if e["event"] == "run_attempt_failed"] == [
        True, True, True]


def test_outages_without_end_are_counted_after_the_bound(tmp_path: Path) -> None:
    from benchctl.acquire.executor import MAX_OUTAGES_PER_RUN

    be = FakeBackend({"r00": ["raise"]})
    ctx = _ctx(tmp_path, be, policy=RetryPolicy(retries=1, backoff_s=0.0), total=1)
    ctx.watches["a"] = ScriptedWatch(["away"])
    out = execute(ctx, _specs(1), [(_bench("a"), be.connect(_bench("a")))])
    assert out["r00"].status == "failed" and out["r00"].attempts == 2
    assert be.calls["r00"] == MAX_OUTAGES_PER_RUN + 2


def test_a_lost_place_requeues_its_run_and_stops_only_that_bench(tmp_path: Path) -> None:
    go = threading.Event()  # bench b captures only once bench a has lost its place
    be = FakeBackend()
    ctx = _ctx(tmp_path, be, total=3)
    lost = ScriptedWatch(["lost"])
    ctx.watches["a"] = lost
    plain_capture = be.capture

    def capture(handle: Any, spec: Any, bench: Any, progress: Any, should_stop: Any) -> Any:
        if bench.name == "a":
            raise OSError("rfc2217 connection closed")
        assert go.wait(30)
        return plain_capture(handle, spec, bench, progress, should_stop)

    def after_failure() -> bool:
        try:
            return ScriptedWatch.after_failure(lost)
        finally:
            go.set()

    be.capture = capture  # type: ignore[method-assign]
    lost.after_failure = after_failure  # type: ignore[method-assign]
    a, b = _bench("a"), _bench("b")
    out = execute(ctx, _specs(3), [(a, be.connect(a)), (b, be.connect(b))])
    assert sorted((o.run_id, o.status, o.bench) for o in out.values()) == [
        ("r00", "complete", "b"), ("r01", "complete", "b"), ("r02", "complete", "b")]
    assert [b for b, _ in ctx.lost] == ["a"] and "taken away" in ctx.lost[0][1]
    events = read_journal(tmp_path / "journal.jsonl")
    lost_ev = [e for e in events if e["event"] == "bench_lost"]
    aborted = [e for e in events if e["event"] == "run_aborted"]
    assert len(lost_ev) == 1 and lost_ev[0]["bench"] == "a"
    assert len(aborted) == 1 and aborted[0]["bench"] == "a"
    assert aborted[0]["run_id"] == lost_ev[0]["requeued"] and "taken away" in aborted[0]["reason"]
    assert "run_failed" not in [e["event"] for e in events]
    assert lost.asked == 1


def test_a_lost_place_without_other_benches_leaves_the_runs_pending(tmp_path: Path) -> None:
    be = FakeBackend({"r01": ["raise"]})
    ctx = _ctx(tmp_path, be, total=3)
    ctx.watches["a"] = ScriptedWatch(["lost"])
    out = execute(ctx, _specs(3), [(_bench("a"), be.connect(_bench("a")))])
    assert sorted(out) == ["r00"] and out["r00"].status == "complete"
    assert [b for b, _ in ctx.lost] == ["a"]


_SIGHUP_CHILD = """
import os, signal, sys, threading
from benchctl.acquire.signals import Signals
from benchctl.errors import Interrupted
stop = threading.Event()
with Signals(stop) as sig:
    os.kill(os.getpid(), signal.SIGHUP)
    assert stop.wait(5)
    print(sig.received, sig.note())
    try:
        sig.check("while testing")
    except Interrupted as exc:
        print("raised:", exc)
assert signal.getsignal(signal.SIGHUP) is signal.SIG_DFL
with Signals(threading.Event(), raise_in_main=True):
    try:
        os.kill(os.getpid(), signal.SIGHUP)
        threading.Event().wait(5)
        print("not raised")
    except Interrupted as exc:
        print("raised in main:", exc)
"""


def test_sighup_is_handled_like_sigterm() -> None:
    r = subprocess.run([sys.executable, "-c", _SIGHUP_CHILD], cwd=REPO, capture_output=True,
                       text=True, timeout=60, env={"PYTHONPATH": str(REPO), "PATH": ""})
    assert r.returncode == 0, (r.returncode, r.stderr)  # on main: killed by SIGHUP (-1)
    lines = r.stdout.splitlines()
    assert lines[0] == ("SIGHUP SIGHUP received: stopping the current run (send again to "
                        "kill)")
    assert lines[1] == "raised: interrupted by SIGHUP while testing; no run was started"
    assert lines[2] == "raised in main: interrupted by SIGHUP"


@pytest.fixture
def no_loop_thread() -> Iterator[None]:
    from benchctl.bench.labgrid import shutdown

    yield
    shutdown()


def _loop_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name == "benchctl-labgrid"]


def test_the_event_loop_thread_ends_with_shutdown(no_loop_thread: None) -> None:
    pytest.importorskip("labgrid")
    from test_labgrid_support import free_port

    from benchctl.bench.labgrid import shutdown
    from benchctl.commands.ports import labgrid_listing
    from benchctl.errors import BenchUnavailable

    address = f"127.0.0.1:{free_port()}"  # nobody listens: refused at once
    for _ in range(2):  # the loop starts again after a shutdown
        with pytest.raises(BenchUnavailable, match="cannot reach the labgrid coordinator"):
            labgrid_listing(address, 5.0)
        assert len(_loop_threads()) == 1
        shutdown()
        deadline = time.monotonic() + 10
        while _loop_threads() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert _loop_threads() == []


def _watch(monkeypatch: pytest.MonkeyPatch, looks: list[Any], record: dict[str, Any]
           ) -> tuple[Any, list[tuple[str, str, dict[str, Any]]], list[str]]:
    """A PlaceWatch whose looks at the coordinator answer from *looks* (a PlaceInfo, or an
    exception to raise), and whose re-acquisition is recorded instead of done."""
    from benchctl.bench.config import LabgridPort
    from benchctl.bench.labgrid import watch as watch_mod

    reports: list[tuple[str, str, dict[str, Any]]] = []
    acquired: list[str] = []
    spec = LabgridPort(place="bench-0", coordinator="127.0.0.1:1")
    w = watch_mod.PlaceWatch("b", spec, record, delay_s=lambda k: 0.0, outage_max_s=60.0,
                             stop=threading.Event(),
                             report=lambda e, m, f: reports.append((e, m, f)))
    answers = iter(looks)

    def look() -> Any:
        got = next(answers)
        if isinstance(got, BaseException):
            raise got
        return got

    def acquire(spec: Any, **kw: Any) -> dict[str, Any]:
        acquired.append(spec.place)
        return {"url": "rfc2217://127.0.0.1:2?ign_set_control", "place_changed": 300.0}

    monkeypatch.setattr(w, "_look", look)
    monkeypatch.setattr(watch_mod, "acquire_place", acquire)
    return w, reports, acquired


def _place(acquired: str | None, changed: float, *, serial: bool = True) -> Any:
    from benchctl.bench.labgrid.lab import PlaceInfo, SerialResource

    path = ("exp-0", "sil", "NetworkSerialPort", "RawSerialPort")
    res = SerialResource(path, True, "bench-0" if acquired else None,
                         {"host": "127.0.0.1", "port": 2})
    return PlaceInfo("bench-0", acquired, changed, "", ("exp-0/sil/NetworkSerialPort",),
                     (("RawSerialPort", res),) if serial else ())


def test_a_quick_coordinator_restart_is_not_a_kick(monkeypatch: pytest.MonkeyPatch) -> None:
    from benchctl.bench.labgrid import identity

    me = identity()
    # the coordinator restarted between the failure and the look: the place is free, and
    # its change stamp is the one benchctl saw when it held it (or older: not saved yet)
    for stamp in (100.0, 42.0):
        record = {"place_changed": 100.0, "allowed": False}
        w, reports, acquired = _watch(monkeypatch, [_place(None, stamp)], record)
        assert w.after_failure() is True
        assert acquired == ["bench-0"] and record["place_changed"] == 300.0
        assert [(e, f["reacquired"]) for e, _, f in reports] == [("lab_back", True)]
    # released by somebody else (the release stamps the place later): lost, not re-acquired
    w, reports, acquired = _watch(monkeypatch, [_place(None, 100.5)],
                                  {"place_changed": 100.0, "allowed": False})
    with pytest.raises(BenchLost, match="released by somebody else"):
        w.after_failure()
    assert acquired == [] and reports == []
    # acquired by somebody else: lost
    w, _, acquired = _watch(monkeypatch, [_place("h/alice", 100.5)], {"place_changed": 100.0})
    with pytest.raises(BenchLost, match="h/alice"):
        w.after_failure()
    assert acquired == []
    # still ours and the coordinator never went away: the bench's own failure
    w, reports, _ = _watch(monkeypatch, [_place(me, 100.0)], {"place_changed": 100.0})
    assert w.after_failure() is False and reports == []
    # a place somebody allowed us is never acquired by benchctl, even when it is free
    w, _, acquired = _watch(monkeypatch, [_place(None, 50.0)],
                            {"place_changed": 100.0, "allowed": True})
    with pytest.raises(BenchLost):
        w.after_failure()
    assert acquired == []


def test_an_outage_is_waited_out_until_place_and_port_are_back(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from benchctl.bench.labgrid import identity
    from benchctl.bench.labgrid.client import CoordinatorAway
    from benchctl.errors import BenchUnavailable

    me = identity()
    away = CoordinatorAway("cannot reach the labgrid coordinator at 127.0.0.1:1")
    looks = [away, away, BenchUnavailable("labgrid place 'bench-0' does not exist"),
             _place(me, 100.0, serial=False), _place(me, 100.0)]
    w, reports, acquired = _watch(monkeypatch, looks, {"place_changed": 100.0})
    assert w.after_failure() is True
    assert [e for e, _, _ in reports] == ["lab_away"] * 4 + ["lab_back"]
    assert reports[-1][2]["reacquired"] is False and acquired == []
    assert "no attempt is counted" in reports[0][1]
    # away longer than --outage-max: lost (resumable), with the reason
    w, _, _ = _watch(monkeypatch, [away] * 3, {"place_changed": 100.0})
    w.outage_max_s = 0.0
    with pytest.raises(BenchLost, match="has been away for 0 s"):
        w.after_failure()


def test_lg_token_goes_to_the_bench_whose_place_it_was_allocated(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from benchctl.bench.config import LabgridPort
    from benchctl.bench.labgrid import reserve as reserve_mod
    from benchctl.bench.labgrid.lab import Reserved
    from benchctl.errors import BenchLocked, BenchUnavailable

    specs = [LabgridPort(place=p, coordinator="127.0.0.1:1") for p in ("bench-0", "bench-1")]
    states = iter(["waiting", "allocated"])
    polled: list[str] = []

    def poll(spec: Any, token: str, stop: Any) -> Reserved:
        polled.append(token)
        return Reserved(token, "h/me", next(states), {"board": "adxl346"}, "bench-1")

    monkeypatch.setattr(reserve_mod, "poll_reservation", poll)
    monkeypatch.setattr(reserve_mod, "RESERVATION_POLL_S", 0.0)
    monkeypatch.delenv("LG_TOKEN", raising=False)
    assert reserve_mod.env_reservation(specs, wait_s=5, stop=None, note=None) is None
    monkeypatch.setenv("LG_TOKEN", "TOK1")
    got = reserve_mod.env_reservation(specs, wait_s=5, stop=None, note=None)
    assert got == ("TOK1", ("127.0.0.1:1", "bench-1")) and polled == ["TOK1", "TOK1"]
    # allocated to a place that is no bench's: one line naming both
    states = iter(["allocated"])
    with pytest.raises(BenchUnavailable, match=r"allocated to place 'bench-1' on 127.0.0.1:1, "
                       r"which is not the place of a bench here \(bench-0\)"):
        reserve_mod.env_reservation(specs[:1], wait_s=5, stop=None, note=None)
    # still waiting when --wait ends: exit 3; expired: exit 3 saying so
    states = iter(["waiting"] * 100)
    with pytest.raises(BenchLocked, match="still waiting after 0 s"):
        reserve_mod.env_reservation(specs, wait_s=0, stop=None, note=None)
    states = iter(["expired"])
    with pytest.raises(BenchUnavailable, match="is expired"):
        reserve_mod.env_reservation(specs, wait_s=5, stop=None, note=None)
