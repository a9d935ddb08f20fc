"""README's "A short tour" runs as written (issue 21): every command of its ``sh`` block, in
order, on the simulator, in a scratch copy of the repository's campaigns/ and configs/.

Each command is run as the shell would (``shlex`` words, ``#`` comments dropped, ``*`` globs
expanded in the scratch directory, ``> FILE`` redirected) with ``python -m benchctl`` for
``benchctl``, and must exit with the code the tour documents (:data:`EXIT`, else 0). Commands
that need what a test machine does not have are not run; each is listed in :data:`NOT_RUN`
with why, and the test fails when the tour gains or loses a command neither list expects.
The tour's own precondition, ``make demo``'s run of campaigns/baud_sweep.yaml (the subset
report is on it), is run first. No browser starts: ``DISPLAY``, ``WAYLAND_DISPLAY`` and
``BROWSER`` are unset, so ``--open`` must say where the page is.
"""

from __future__ import annotations

import glob
import json
import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

#: tour commands not run here, and why
NOT_RUN = {
    ". .venv/bin/activate": "shell setup: the test runs this interpreter's benchctl "
                            "(python -m benchctl)",
    "benchctl probe --port /dev/ttyUSB0": (
        "needs a device on /dev/ttyUSB0 (hardware); probe --bench is tested in "
        "tests/test_device_transport.py"),
}
#: the exit code of a tour command when it is not 0, as its comment documents. Here every
#: command succeeds: `report --check` on odr_sweep meets its 9 expected values (exit 1 would
#: be a failed limit or expectation), compare sees the deterministic simulator's same data
#: twice (exit 1 would be past a tolerance)
EXIT: dict[str, int] = {}
#: what `make demo` leaves and the tour's subset report needs
PRECONDITION = ["run", "campaigns/baud_sweep.yaml"]


def tour_commands() -> list[str]:
    """The command lines of README's tour (comment-only continuation lines dropped)."""
    readme = (REPO / "README.md").read_text("utf-8")
    block = readme.split("## A short tour", 1)[1].split("```sh", 1)[1].split("```", 1)[0]
    return [ln.split("  #", 1)[0].strip() for ln in block.splitlines()
            if ln.strip() and not ln.lstrip().startswith("#")]


def _argv(words: list[str], cwd: Path) -> tuple[list[str], str | None]:
    """The words with globs expanded as sh does (a pattern matching nothing stays) and a
    ``> FILE`` redirection split off."""
    out_file = None
    if ">" in words:
        i = words.index(">")
        words, out_file = words[:i], words[i + 1]
    argv = []
    for w in words:
        hits = sorted(glob.glob(w, root_dir=cwd)) if any(c in w for c in "*?[") else []
        argv += hits or [w]
    return argv, out_file


def _run(args: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "benchctl", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=900, check=False)


def test_tour_commands_are_all_accounted_for() -> None:
    cmds = tour_commands()
    assert all(c.startswith("benchctl ") or c in NOT_RUN for c in cmds), cmds
    assert set(NOT_RUN) <= set(cmds), "NOT_RUN names a command the tour no longer has"
    assert set(EXIT) <= set(cmds)
    assert any("--only" in c for c in cmds) and any(c.startswith("benchctl compare") for c in cmds)


def test_the_readme_tour_runs_as_written(tmp_path: Path) -> None:
    work = tmp_path / "clone"
    work.mkdir()
    for d in ("campaigns", "configs"):
        shutil.copytree(REPO / d, work / d)
    env = {k: v for k, v in os.environ.items()
           if k not in ("DISPLAY", "WAYLAND_DISPLAY", "BROWSER")}
    pre = _run(PRECONDITION, work, env)
    assert pre.returncode == 0, pre.stderr[-2000:]
    ran = []
    for cmd in tour_commands():
        if cmd in NOT_RUN:
            continue
        argv, out_file = _argv(shlex.split(cmd, comments=True)[1:], work)
        proc = _run(argv, work, env)
        expected = EXIT.get(cmd, 0)
        assert proc.returncode == expected, (
            f"{cmd}: exit {proc.returncode}, documented {expected}\n{proc.stderr[-3000:]}")
        if out_file:
            (work / out_file).write_text(proc.stdout, encoding="utf-8")
        ran.append((cmd, proc))
    by = dict(ran)
    assert len(ran) == len(tour_commands()) - len(NOT_RUN)
    # what the commands say they leave
    schema = json.loads((work / "campaign.schema.json").read_text("utf-8"))
    assert "properties" in schema
    latest = work / "results" / "odr_sweep" / "latest"
    assert (latest / "report.html").is_file() and (latest / "summary.csv").is_file()
    meta = json.loads((latest / "report.json").read_text("utf-8"))["runs"][0]["metadata"]
    assert meta == {"operator": "Ann", "dut": "SN-0042"}
    [subset] = [p for c, p in ran if "--only" in c]
    assert "--open: no web browser could be opened here; the page is " in subset.stderr
    assert "1 of 11 runs" in subset.stdout
    filtered = sorted((latest / "reports").glob("*/report.json"))
    assert any(json.loads(p.read_text("utf-8"))["analysis_settings"]["filters"]
               for p in filtered)
    assert (work / "cmp.html").is_file()
    assert list((work / "export").glob("0002_*.samples.csv"))
    [csv_run] = [p for c, p in ran if c.startswith("benchctl analyze export/")]
    assert "rate" in csv_run.stdout
    assert (work / "mybench.yaml").is_file()
    assert by["benchctl report --check"].returncode == 0
