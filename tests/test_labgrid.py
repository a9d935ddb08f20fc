"""Benches in a labgrid lab, for real on loopback: coordinator, exporters serving SIL ptys
through ser2net, places (tests/test_labgrid_support.py). Each test has its own lab.

What is checked here: a campaign over both places in parallel (files, provenance, journal),
the places are released after success and after exit 3; ``probe`` and ``calibrate`` acquire
the place like ``run`` and release it, also after a hang-up (SIGHUP); a place held by a
running benchctl is exit 3 naming the holder (another host) or refused at the bench lock
(another spelling of the coordinator); a hang-up of the terminal a campaign runs on ends it
like SIGTERM (journalled, place released, exit 130); a kill -9 leaves the place acquired, a
fresh run then exits 3 saying so and ``--resume`` takes it over; a place of another user is
exit 3 naming them, unless they allowed us; a dead exporter mid-run is a clean, retried,
recorded failure. Every holder holds its place until the test ends it (a campaign longer
than any test, stopped by a signal): nothing depends on how fast anything runs.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import pytest
from test_labgrid_support import (
    CMD_S,
    Lab,
    OnTerminal,
    benchctl,
    benchctl_all,
    journal,
    kill_group,
    lab_on_loopback,
    start_benchctl,
    wait_until,
    who_am_i,
)
from test_labgrid_support import wait_line as wait_for

from benchctl.acquire.runfile import read_run

pytestmark = pytest.mark.firmware

#: Frames of a run that outlasts any test (≈ 9 min at 115200 baud): a holder that holds the
#: place until the test stops it.
ENDLESS = 2_000_000


@pytest.fixture
def lab(tmp_path: Path, request: pytest.FixtureRequest) -> Iterator[Lab]:
    yield from lab_on_loopback(tmp_path, getattr(request, "param", 2))


def campaign(folder: Path, name: str, *, runs: int = 4, frames: int = 1500) -> Path:
    """A smoke.yaml-like campaign: ODR 100/3200 Hz x baud 115200/230400 (x repeats); one
    run (ODR 100 Hz, 115200 baud) when *runs* is 1."""
    p = folder / f"{name}.yaml"
    sweep = ("  odr_hz: [100]\n  usart_baud: 115200\n" if runs == 1 else
             "  odr_hz: [100, 3200]\n  usart_baud: [115200, 230400]\n")
    p.write_text(f"name: {name}\nsweep:\n{sweep}  axis: y\nrepeats: {max(1, runs // 4)}\n"
                 f"capture:\n  frames: {frames}\n  settle_s: 0.05\n")
    return p


def _one_line(stderr: str) -> str:
    lines = [x for x in stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    return lines[0]


def test_two_places_in_parallel_provenance_and_release(lab: Lab, tmp_path: Path) -> None:
    me = who_am_i()
    before = lab.listing()
    assert [p["state"] for p in before["places"]] == ["free", "free"]
    assert [p["serial_ports"][0]["exporter"] for p in before["places"]] == ["exp-0", "exp-1"]
    # the coordinator comes from LG_COORDINATOR (the lab's environment), as labgrid's own tools
    a, b = lab.bench(tmp_path, 0, coordinator=False), lab.bench(tmp_path, 1, coordinator=False)
    camp = campaign(tmp_path, "lab2")
    r = benchctl(tmp_path, lab, "run", camp, "--bench", a, "--bench", b, "--out", "out",
                 "--json", "--retries", "0")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["counts"]["complete"] == 4 and set(s["benches"]) == {"lab0", "lab1"}
    run_dir = Path(s["run_dir"])
    start = journal(run_dir)[0]
    assert start["event"] == "campaign_start" and set(start["labgrid"]) == {"lab0", "lab1"}
    used = set()
    for f in sorted((run_dir / "runs").glob("*.h5")):
        data = read_run(f)
        assert data.status == "complete" and data.n_samples == 1500
        assert (data.redecode() == data.samples).all()
        assert data.identity["board"] == "host-sil"
        bench = data.extra["bench_name"]
        used.add(bench)
        i = int(bench[-1])
        rec = data.extra["labgrid"]  # this file's bench's place
        assert rec == start["labgrid"][bench]
        assert rec["place"] == f"bench-{i}" and rec["exporter"] == f"exp-{i}"
        assert rec["coordinator"] == lab.address and rec["acquired_by"] == me
        assert rec["resource"] == f"exp-{i}/sil/NetworkSerialPort/RawSerialPort"
        assert rec["url"].startswith("rfc2217://127.0.0.1:") and rec["reused"] is False
        assert rec["allowed"] is False and rec["reservation"] is None
        assert rec["serial"] == before["places"][i]["serial_ports"][0]["serial"]
        assert data.bench.port.labgrid is not None
        assert data.bench.port.labgrid.place == f"bench-{i}"
    assert used == {"lab0", "lab1"}  # both places did runs
    # released after success
    assert [lab.holder(p) for p in lab.places] == [None, None]
    out = benchctl(tmp_path, lab, "ports", "--labgrid")
    assert out.returncode == 0, out.stderr
    assert "place bench-0\tfree" in out.stdout and "place bench-1\tfree" in out.stdout

    # exit 3 before any run (a place that does not exist): the place taken first is released
    missing = lab.bench(tmp_path, 0, place="no-such-place")
    r = benchctl(tmp_path, lab, "run", camp, "--bench", a, "--bench", missing, "--out", "out2")
    assert r.returncode == 3
    assert "labgrid place 'no-such-place' does not exist" in _one_line(r.stderr)
    assert not (tmp_path / "out2").exists()
    assert lab.holder("bench-0") is None


def test_probe_and_calibrate_acquire_and_release_also_on_hangup(lab: Lab,
                                                                tmp_path: Path) -> None:
    url = f"labgrid://{lab.address}/bench-0"
    r = benchctl(tmp_path, lab, "probe", "--port", url, "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["identity"]["board"] == "host-sil"
    assert lab.holder("bench-0") is None  # acquired for the probe, released after it
    # another user's place: exit 3 naming them, and it stays theirs
    assert lab.client("-p", "bench-1", "acquire", LG_USERNAME="alice").returncode == 0
    r = benchctl(tmp_path, lab, "probe", "--port", f"labgrid://{lab.address}/bench-1")
    assert r.returncode == 3 and "is acquired by" in _one_line(r.stderr)
    assert "/alice (since " in r.stderr and lab.holder("bench-1").endswith("/alice")
    assert lab.client("-p", "bench-1", "release", LG_USERNAME="alice").returncode == 0

    # a wedged board keeps probe and calibrate waiting while they hold the place; the
    # terminal hangs up: exit 130, the place is released
    lab.stop_sil(0)
    bench = lab.bench(tmp_path, 0)
    for args in (["probe", "--port", url, "--timeout", "60"],
                 ["calibrate", "--bench", str(bench)]):
        term = OnTerminal(tmp_path, lab, *args)
        try:
            wait_until(f"{args[0]} to hold the place", lambda: lab.holder("bench-0"))
            term.hang_up()
            assert term.proc.wait(CMD_S) == 130, args
        finally:
            term.close()
        assert lab.holder("bench-0") is None, args
    lab.resume_sil(0)


@pytest.mark.parametrize("lab", [1], indirect=True)
def test_held_place_hangup_kill9_resume_and_allow(lab: Lab, tmp_path: Path) -> None:
    me = who_am_i()
    bench = lab.bench(tmp_path, 0)
    endless = campaign(tmp_path, "held", runs=1, frames=ENDLESS)
    run = ["run", endless, "--bench", bench, "--out", "out", "--retries", "0"]

    # a running campaign holds the place (on a terminal, as over SSH)
    term = OnTerminal(tmp_path, lab, *run)
    try:
        term.wait_text("campaign:")
        assert lab.holder("bench-0") == me
        held = lab.listing()["places"][0]["serial_ports"][0]
        assert held["acquired"] == "bench-0" and held["url"].startswith("rfc2217://")
        # refused, at once: another host's benchctl (exit 3 naming the holder, nothing
        # created), the same place spelled 'localhost' (the same bench lock: refused by pid),
        # the same identity with another lock directory (not called a dead benchctl's)
        other = lab.bench(tmp_path, 0, place="bench-0")
        other.write_text(other.read_text().replace("127.0.0.1:", "localhost:"))
        elsewhere = [*run[:2], "--bench", other, "--out", "elsewhere"]
        host, spelled, lockdir = benchctl_all(tmp_path, lab, [
            ([*run[:-4], "--out", "elsewhere"],
             {"LG_HOSTNAME": "other-host", "BENCHCTL_LOCK_DIR": str(tmp_path / "locks-b")}),
            (elsewhere, {}),
            ([*run[:-4], "--out", "elsewhere"], {"BENCHCTL_LOCK_DIR": str(tmp_path / "locks-c")}),
        ])
        line = _one_line(host.stderr)
        assert host.returncode == 3
        assert f"labgrid place 'bench-0' on coordinator {lab.address} is acquired by {me}" in line
        assert not (tmp_path / "elsewhere").exists()
        line = _one_line(spelled.stderr)
        assert spelled.returncode == 3 and f"is locked by pid {term.proc.pid}" in line
        line = _one_line(lockdir.stderr)
        assert lockdir.returncode == 3 and "without a running benchctl" not in line
        assert "by a benchctl with another lock directory" in line
        # the terminal hangs up (SIGHUP): journalled, the place released, exit 130
        term.hang_up()
        assert term.proc.wait(CMD_S) == 130
    finally:
        term.close()
    assert lab.holder("bench-0") is None
    run_dir = next((tmp_path / "out" / "held").glob("2*"))
    events = journal(run_dir)
    assert events[-1]["event"] == "campaign_end" and events[-1]["signal"] == "SIGHUP"
    assert events[-1]["status"] == "interrupted" and events[-1]["exit_code"] == 130
    aborted = [e for e in events if e["event"] == "run_aborted"]
    assert len(aborted) == 1 and "SIGHUP" in aborted[0]["reason"]

    # kill -9 mid-run leaves the place acquired by us ...
    p2 = start_benchctl(tmp_path, lab, *run)
    try:
        wait_for(p2, "campaign:")
    finally:
        p2.kill()
        p2.communicate()
    assert lab.holder("bench-0") == me
    # ... a fresh run is refused (exit 3, says what to do) ...
    r = benchctl(tmp_path, lab, *run)
    line = _one_line(r.stderr)
    assert r.returncode == 3 and "killed (kill -9" in line and "--resume" in line
    assert f"labgrid-client -x {lab.address} -p bench-0 release" in line
    # ... --resume of that run directory takes it over (the run shortened: --force),
    # finishes, and releases it
    endless.write_text(endless.read_text().replace(f"frames: {ENDLESS}", "frames: 1500"))
    r = benchctl(tmp_path, lab, *run, "--resume", "--force", "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["counts"]["complete"] == 1
    assert any("reusing labgrid place 'bench-0'" in n for n in s["notes"])
    starts = [e for e in journal(Path(s["run_dir"])) if e["event"] == "campaign_start"]
    assert [x["labgrid"]["lab0"]["reused"] for x in starts][-2:] == [False, True]
    assert lab.holder("bench-0") is None

    # a place somebody acquired by hand: exit 3 naming them, nothing started ...
    camp = campaign(tmp_path, "allow", runs=1)
    got = lab.client("-p", "bench-0", "acquire", LG_USERNAME="alice")
    assert got.returncode == 0, got.stderr
    r = benchctl(tmp_path, lab, "run", camp, "--bench", bench, "--out", "out3")
    assert r.returncode == 3 and "/alice (since " in _one_line(r.stderr)
    assert not (tmp_path / "out3").exists()
    # ... until they allow us: then it is used as it is and stays theirs
    assert lab.client("-p", "bench-0", "allow", me, LG_USERNAME="alice").returncode == 0
    r = benchctl(tmp_path, lab, "run", camp, "--bench", bench, "--out", "out3", "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    rec = journal(Path(s["run_dir"]))[0]["labgrid"]["lab0"]
    assert rec["allowed"] is True and rec["acquired_by"].endswith("/alice")
    assert any("who allowed you" in n for n in s["notes"])
    assert lab.holder("bench-0").endswith("/alice")
    assert lab.client("-p", "bench-0", "release", LG_USERNAME="alice").returncode == 0


def test_dead_exporter_mid_run_is_a_clean_retried_recorded_failure(lab: Lab,
                                                                    tmp_path: Path) -> None:
    a, b = lab.bench(tmp_path, 0), lab.bench(tmp_path, 1)
    camp = campaign(tmp_path, "dead", runs=8, frames=2000)
    p = start_benchctl(tmp_path, lab, "run", camp, "--bench", a, "--bench", b, "--out", "out",
                       "--json", "--retries", "1", "--backoff", "0.2")
    try:
        assert p.stderr is not None
        lines: list[str] = []
        wait_for(p, "[lab1] complete ", stream=p.stderr, seen=lines)  # --json: events on stderr
        kill_group(lab.exporters[1])  # the exporter host dies: exporter and its ser2net
        out, err = p.communicate(timeout=CMD_S)
    finally:
        p.kill()
    err = "".join(lines) + err
    assert p.returncode == 1, err
    assert "Traceback" not in err
    s = json.loads(out)
    runs = s["runs"]
    failed = [x for x in runs if x["status"] == "failed"]
    assert failed and all(x["bench"] == "lab1" for x in failed)
    assert {x["bench"] for x in runs if x["status"] == "complete"} == {"lab0", "lab1"}
    run_dir = Path(s["run_dir"])
    events = journal(run_dir)
    retried = [e for e in events if e["event"] == "run_attempt_failed"
               and e["bench"] == "lab1" and e["retry_in_s"] is not None]
    assert retried, "the failed attempt was retried"
    gone = [e for e in events if e["event"] == "run_failed"]
    assert gone and all(e["bench"] == "lab1" for e in gone)
    assert any("exporter is offline" in e["reason"] for e in events
               if e["event"] == "run_attempt_failed")
    for e in events:
        if e["event"] == "run_attempt_failed":
            data = read_run(run_dir / e["file"])
            assert data.status == "failed" and data.error == e["reason"]
            assert data.extra["labgrid"]["exporter"] == "exp-1"
    # both places are released (also the one whose exporter is gone)
    assert [lab.holder(x) for x in lab.places] == [None, None]

