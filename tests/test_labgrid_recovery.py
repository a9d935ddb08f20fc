"""A labgrid lab that misbehaves under a running campaign, for real on loopback
(tests/test_labgrid_support.py): the coordinator dies and comes back (the outage is waited
out, no run is failed, the place is acquired again), somebody kicks the place and takes it
(the campaign stops resumably, exit 3, nothing failed), a board wedges (labgrid's power
driver cycles it, the retry completes), and places are reserved (``ports --labgrid`` shows
it, ``run`` refuses or, with ``--wait``, queues a reservation and runs once it is allocated;
``$LG_TOKEN`` of a reservation by tag is honoured). Each step waits for an event (a line
printed, a state reached), never for a time.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from pathlib import Path

import pytest
from test_labgrid import ENDLESS, campaign
from test_labgrid_support import (
    CMD_S,
    Lab,
    benchctl,
    journal,
    lab_on_loopback,
    start_benchctl,
    wait_line,
    who_am_i,
)

from benchctl.acquire.runfile import read_run

pytestmark = pytest.mark.firmware


@pytest.fixture
def lab(tmp_path: Path, request: pytest.FixtureRequest) -> Iterator[Lab]:
    yield from lab_on_loopback(tmp_path, 1, power=getattr(request, "param", False))


def test_outage_is_waited_out_and_a_kick_stops_resumably(lab: Lab, tmp_path: Path) -> None:
    me = who_am_i()
    bench = lab.bench(tmp_path, 0)
    endless = campaign(tmp_path, "outage", runs=1, frames=ENDLESS)
    p = start_benchctl(tmp_path, lab, "run", endless, "--bench", bench, "--out", "out",
                       "--retries", "0", "--backoff", "0.2", "--backoff-max", "0.5",
                       "--heartbeat", "0.2")
    seen: list[str] = []
    try:
        wait_line(p, "heartbeat", seen=seen)  # streaming
        lab.outage()  # coordinator, exporter and ser2net die: the stream breaks
        wait_line(p, "no attempt is counted", seen=seen)
        lab.restore()  # a new coordinator: it has forgotten the acquisition
        wait_line(p, "acquired place 'bench-0' again", seen=seen)
        wait_line(p, "heartbeat", seen=seen)  # streaming again, on the new ser2net port
        assert lab.holder("bench-0") == me
        # somebody kicks us out and takes the place: stop, resumably, nothing failed
        kick = lab.client("-p", "bench-0", "release", "--kick", LG_USERNAME="alice")
        assert kick.returncode == 0, kick.stderr
        assert lab.client("-p", "bench-0", "acquire", LG_USERNAME="alice").returncode == 0
        out, err = p.communicate(timeout=CMD_S)
    finally:
        p.kill()
    text = "".join(seen) + out
    assert p.returncode == 3, text + err
    assert "Traceback" not in err
    assert "was released by somebody else" in text + err or "was taken away" in text + err
    assert lab.holder("bench-0").endswith("/alice")  # theirs now; benchctl left it alone
    run_dir = next((tmp_path / "out" / "outage").glob("2*"))
    events = journal(run_dir)
    kinds = [e["event"] for e in events]
    assert "run_failed" not in kinds  # neither the outage nor the kick failed the run
    away = [e for e in events if e["event"] == "lab_away"]
    back = [e for e in events if e["event"] == "lab_back"]
    assert away and back and back[0]["reacquired"] is True
    assert all(e["retry_in_s"] <= 0.5 for e in away)
    uncounted = [e for e in events if e["event"] == "run_attempt_failed"]
    assert uncounted and all(e.get("counted") is False for e in uncounted)
    assert "bench_lost" in kinds
    end = events[-1]
    assert end["event"] == "campaign_end" and end["status"] == "stopped"
    assert end["exit_code"] == 3 and end["pending"] == 1 and end["failed"] == 0
    for e in events:
        if e["event"] in ("run_attempt_failed", "run_aborted") and e.get("file"):
            assert read_run(run_dir / e["file"]).status in ("failed", "aborted")
    # the summary says how to go on
    summary = json.loads((run_dir / "summary.json").read_text())
    assert "--resume continues" in summary["stop_reason"]
    assert lab.client("-p", "bench-0", "release", LG_USERNAME="alice").returncode == 0


@pytest.mark.parametrize("lab", [True], indirect=True)
def test_a_wedged_board_is_power_cycled_through_the_place(lab: Lab, tmp_path: Path) -> None:
    assert lab.power is not None
    listing = lab.listing()["places"][0]
    assert listing["power"] == ["NetworkPowerPort"]
    bench = lab.bench(tmp_path, 0, timeout_s=0.3)
    camp = campaign(tmp_path, "wedged", runs=1)
    lab.stop_sil(0)  # wedged before the run starts: nothing answers
    r = benchctl(tmp_path, lab, "run", camp, "--bench", bench, "--out", "out", "--json",
                 "--retries", "1", "--backoff", "0")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["counts"]["complete"] == 1 and s["runs"][0]["attempts"] == 2
    assert lab.power.log == [(0, 0), (0, 1)]  # off, then on (which let the board run again)
    events = journal(Path(s["run_dir"]))
    cycles = [e for e in events if e["event"] == "power_cycle"]
    assert len(cycles) == 1 and cycles[0]["ok"] is True
    assert cycles[0]["resource"] == "NetworkPowerPort"
    assert [e["event"] for e in events].index("power_cycle") > [
        e["event"] for e in events].index("run_attempt_failed")
    assert lab.holder("bench-0") is None


def _reserve(lab: Lab, *filters: str, **env: str) -> str:
    r = lab.client("reserve", "--shell", *(filters or ("name=bench-0",)), **env)
    assert r.returncode == 0, r.stderr
    m = re.search(r"LG_TOKEN=(\w+)", r.stdout)
    assert m, r.stdout
    return m.group(1)


def test_reservations_are_shown_refused_waited_for_and_used(lab: Lab, tmp_path: Path) -> None:
    me = who_am_i()
    bench = lab.bench(tmp_path, 0)
    camp = campaign(tmp_path, "booked", runs=1)
    token = _reserve(lab, LG_USERNAME="alice")
    out = benchctl(tmp_path, lab, "ports", "--labgrid")
    assert out.returncode == 0, out.stderr
    assert re.search(rf"place bench-0\treserved for \S+/alice \(reservation {token}, "
                     r"allocated\)", out.stdout), out.stdout
    place = lab.listing()["places"][0]  # what ports --labgrid --json prints
    assert place["state"] == "reserved" and place["reservation"]["token"] == token
    # not ours: refused, naming the owner and the token
    r = benchctl(tmp_path, lab, "run", camp, "--bench", bench, "--out", "out")
    assert r.returncode == 3 and "reserved for" in r.stderr and token in r.stderr
    assert not (tmp_path / "out").exists()
    # --wait: benchctl queues its own reservation and runs once alice's is gone
    p = start_benchctl(tmp_path, lab, "run", camp, "--bench", bench, "--out", "out",
                       "--json", "--wait", "60")
    try:
        assert p.stderr is not None
        lines = wait_line(p, "waiting for it through reservation", stream=p.stderr)
        mine = re.search(r"through reservation (\w+)", lines[-1])
        assert mine and mine.group(1) != token
        cancel = lab.client("cancel-reservation", token, LG_USERNAME="alice")
        assert cancel.returncode == 0, cancel.stderr
        out_text, err = p.communicate(timeout=CMD_S)
    finally:
        p.kill()
    assert p.returncode == 0, err
    rec = journal(Path(json.loads(out_text)["run_dir"]))[0]["labgrid"]["lab0"]
    assert rec["reservation"] == mine.group(1) and rec["acquired_by"] == me
    assert lab.listing()["reservations"] == []  # benchctl cancelled its own
    assert lab.holder("bench-0") is None
    # LG_TOKEN: our own reservation by tag (labgrid-client reserve board=adxl346) is used
    # for the place it was allocated to, and stays ours
    tagged = lab.client("-p", "bench-0", "set-tags", "board=adxl346")
    assert tagged.returncode == 0, tagged.stderr
    out = benchctl(tmp_path, lab, "ports", "--labgrid")
    assert "place bench-0\tfree\n  tags board=adxl346\n" in out.stdout, out.stdout
    token = _reserve(lab, "board=adxl346")
    r = benchctl(tmp_path, lab, "run", camp, "--bench", bench, "--out", "out", "--json",
                 LG_TOKEN=token)
    assert r.returncode == 0, r.stderr
    rec = journal(Path(json.loads(r.stdout)["run_dir"]))[0]["labgrid"]["lab0"]
    assert rec["reservation"] == token
    booked = lab.listing()["reservations"]
    assert [(x["token"], x["filters"]) for x in booked] == [(token, {"board": "adxl346"})]
    assert lab.client("cancel-reservation", token).returncode == 0
