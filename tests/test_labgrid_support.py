"""A labgrid lab on loopback for the tests (no tests here).

:class:`Lab` starts, all on 127.0.0.1 at free ports chosen now: ``labgrid-coordinator`` (its
own working directory, so its places.yaml is private), one firmware SIL
(``firmware/build/host/benchctl-sil``: the real C core on a pty) per bench, one
``labgrid-exporter`` per bench exporting that pty as a ``RawSerialPort`` (the exporter serves
it through ser2net as a ``NetworkSerialPort`` while a place holds it), and one place per bench
made with ``labgrid-client create`` + ``add-match`` — exactly the set-up of
docs/automation.md. With ``power=True`` each exporter also exports a ``NetworkPowerPort``
(labgrid's ``simplerest`` model) served by a :class:`PowerSwitch` on loopback, whose "on"
continues a SIL the test stopped (SIGSTOP: a wedged board). :meth:`Lab.outage` kills the
coordinator and the exporters (with their ser2net), :meth:`Lab.restore` brings them back on
the same port (places re-created when the coordinator had not saved them yet).
:meth:`Lab.close` ends every process it started (SIGTERM to the process group, bounded waits,
then SIGKILL).

Synchronisation is by events only (a line printed, a state reached), never by sleeping:
:func:`wait_line` reads a process's output, :func:`wait_until` polls a condition.

Missing tools skip the test, or fail it with ``BENCHCTL_REQUIRE_TOOLS=1`` (CI).
"""

from __future__ import annotations

import contextlib
import http.server
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

import pytest
import yaml
from test_firmware_support import REPO, SIL_BIN, make, require

BIN = Path(sys.executable).parent
#: Longest wait for a process to come up or go away, s. These and CMD_S are bounds against
#: a hang, never a synchronisation (nothing waits for them to pass); generous, since a loaded
#: 2-core machine starts a Python process in 10-20 s.
START_S = 60.0
STOP_S = 5.0
#: Longest time one benchctl command of a test may take, s.
CMD_S = 300.0


def lab_tool(name: str) -> str:
    """Path of a labgrid console script (next to this Python) or of ser2net."""
    for cand in (BIN / name, shutil.which(name), Path("/usr/sbin") / name):
        if cand and Path(cand).is_file() and os.access(cand, os.X_OK):
            return str(cand)
    return name


def require_labgrid(*tools: str) -> None:
    """Skip the test without the labgrid package or one of *tools* (labgrid's console
    scripts, ser2net); with ``BENCHCTL_REQUIRE_TOOLS=1`` (CI) fail it instead."""
    missing = [t for t in tools if not Path(lab_tool(t)).is_file()]
    try:
        import labgrid  # noqa: F401
    except ImportError:
        missing.append("the labgrid package (pip install 'benchctl[labgrid]')")
    if missing:
        if os.environ.get("BENCHCTL_REQUIRE_TOOLS") == "1":
            pytest.fail(f"needs {', '.join(missing)} (BENCHCTL_REQUIRE_TOOLS=1)")
        pytest.skip(f"needs {', '.join(missing)} (not installed)")


def require_lab() -> None:
    """Everything a :class:`Lab` needs: labgrid, its coordinator/exporter/client, ser2net,
    and the SIL (built here)."""
    require_labgrid("labgrid-coordinator", "labgrid-exporter", "labgrid-client", "ser2net")
    require("make", "gcc")
    make("sil")


def end_loop_thread() -> None:
    """End benchctl's labgrid event-loop thread in this (pytest) process, as the lab
    fixtures do after each test, and check that it is gone ("benchctl-labgrid" must not
    outlive the labgrid tests)."""
    from benchctl.bench.labgrid import shutdown

    shutdown()
    left = [t.name for t in threading.enumerate() if t.name == "benchctl-labgrid"]
    assert not left, f"thread(s) still alive after shutdown(): {left}"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _stop(proc: subprocess.Popen[Any]) -> None:
    """SIGTERM the process group (exporter + its ser2net), bounded waits, then SIGKILL."""
    if proc.poll() is not None:
        return
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGTERM)
    try:
        proc.wait(STOP_S)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(STOP_S)


def kill_group(proc: subprocess.Popen[Any]) -> None:
    """SIGKILL a process group (an exporter host dying: the exporter and its ser2net)."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(STOP_S)


def wait_until(what: str, cond: Callable[[], Any], timeout_s: float = START_S) -> Any:
    """Poll *cond* until it returns something true (bounded); AssertionError naming *what*."""
    deadline = time.monotonic() + timeout_s
    while not (got := cond()):
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)
    return got


class PowerSwitch:
    """An HTTP power switch for labgrid's ``simplerest`` model on loopback: ``GET
    /outlet/<i>/<0|1>`` switches outlet i, ``GET /outlet/<i>`` reads it. Switching on after
    off calls ``on_power_on(i)`` (the board boots). ``log``: every switching, in order."""

    def __init__(self, on_power_on: Callable[[int], None]) -> None:
        self.log: list[tuple[int, int]] = []
        self.state: dict[int, int] = {}
        switch = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self) -> None:
                parts = self.path.strip("/").split("/")
                index = int(parts[1])
                if len(parts) == 3:
                    value = int(parts[2])
                    was = switch.state.get(index, 1)
                    switch.state[index] = value
                    switch.log.append((index, value))
                    if value and not was:
                        on_power_on(index)
                body = str(switch.state.get(index, 1)).encode()
                self.send_response(200)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *args: Any) -> None:
                pass

        self.server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}/outlet/{{index}}/{{value}}"
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


class Lab:
    """Coordinator + per bench a SIL, an exporter and a place ``bench-<i>`` (with
    *power*, also a power outlet per place)."""

    def __init__(self, tmp: Path, n: int = 2, *, power: bool = False) -> None:
        self.tmp = tmp
        self.procs: list[subprocess.Popen[Any]] = []
        self.port = free_port()
        self.address = f"127.0.0.1:{self.port}"
        self.sils: list[subprocess.Popen[Any]] = []
        self.exporters: list[subprocess.Popen[Any]] = []
        self.places = [f"bench-{i}" for i in range(n)]
        self.power = PowerSwitch(self.resume_sil) if power else None
        self.ttys: list[str] = []
        try:
            self._start(n)
        except BaseException:
            self.close()
            raise

    def stop_sil(self, i: int) -> None:
        """Freeze SIL *i* (SIGSTOP): a wedged board that answers nothing."""
        os.kill(self.sils[i].pid, signal.SIGSTOP)

    def resume_sil(self, i: int) -> None:
        """Let SIL *i* run again (SIGCONT)."""
        with contextlib.suppress(ProcessLookupError):
            os.kill(self.sils[i].pid, signal.SIGCONT)

    def env(self, **extra: str) -> dict[str, str]:
        env = dict(os.environ)
        env["LG_COORDINATOR"] = self.address
        env["PATH"] = f"{BIN}{os.pathsep}{env.get('PATH', '')}{os.pathsep}/usr/sbin"
        env.update(extra)
        return env

    def _spawn(self, args: list[str], log: str, cwd: Path | None = None
               ) -> subprocess.Popen[Any]:
        out = open(self.tmp / log, "w")  # noqa: SIM115 (closed with the process)
        proc = subprocess.Popen(args, cwd=cwd or self.tmp, env=self.env(), stdout=out,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                start_new_session=True)
        out.close()
        self.procs.append(proc)
        return proc

    def _start(self, n: int) -> None:
        (self.tmp / "coordinator").mkdir()
        self.coordinator = self._coordinator()
        self.ttys = [self._sil(i) for i in range(n)]
        self._wait_listening()
        self._exporters()
        self.client_all([["-p", p, "create"] for p in self.places])
        self.client_all([["-p", p, "add-match", f"exp-{i}/sil/NetworkSerialPort"]
                         for i, p in enumerate(self.places)])
        if self.power is not None:
            self.client_all([["-p", p, "add-match", f"exp-{i}/sil/NetworkPowerPort"]
                             for i, p in enumerate(self.places)])
        self._wait_resources()

    def _coordinator(self) -> subprocess.Popen[Any]:
        return self._spawn([lab_tool("labgrid-coordinator"), "-l", self.address],
                           "coordinator.log", cwd=self.tmp / "coordinator")

    def _exporters(self) -> None:
        self.exporters = []
        for i, tty in enumerate(self.ttys):
            cfg = self.tmp / f"exporter-{i}.yaml"
            group: dict[str, Any] = {"RawSerialPort": {"port": tty, "speed": 115200}}
            if self.power is not None:
                group["NetworkPowerPort"] = {"model": "simplerest", "host": self.power.url,
                                             "index": i}
            cfg.write_text(yaml.safe_dump({"sil": group}))
            self.exporters.append(self._spawn(
                [lab_tool("labgrid-exporter"), "-c", self.address, "--name", f"exp-{i}",
                 "--hostname", "127.0.0.1", str(cfg)], f"exporter-{i}.log"))

    def _wait_resources(self) -> None:
        want = len(self.ttys) * (2 if self.power is not None else 1)
        wait_until("the exporters to register",
                   lambda: len(self.listing()["resources"]) >= want)

    def outage(self) -> None:
        """The coordinator dies, and with it the exporters (they exit without it) and their
        ser2net: SIGKILL to each process group."""
        for proc in [self.coordinator, *self.exporters]:
            kill_group(proc)

    def restore(self) -> None:
        """The coordinator and the exporters start again on the same address; a coordinator
        that had not saved its places yet (it saves every 15 s) gets them re-created."""
        self.coordinator = self._coordinator()
        self._wait_listening()
        self._exporters()
        have = {p["place"] for p in self.listing()["places"]}
        missing = [(i, p) for i, p in enumerate(self.places) if p not in have]
        if missing:
            self.client_all([["-p", p, "create"] for _, p in missing])
            self.client_all([["-p", p, "add-match", f"exp-{i}/sil/NetworkSerialPort"]
                             for i, p in missing])
            if self.power is not None:
                self.client_all([["-p", p, "add-match", f"exp-{i}/sil/NetworkPowerPort"]
                                 for i, p in missing])
        self._wait_resources()

    def _sil(self, i: int) -> str:
        link = self.tmp / f"sil-{i}.tty"
        proc = subprocess.Popen([str(SIL_BIN), "--link", str(link), "--seed", str(i + 1)],
                                stdout=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True,
                                start_new_session=True)
        self.procs.append(proc)
        self.sils.append(proc)
        assert proc.stdout is not None
        banner = proc.stdout.readline()  # "benchctl-sil: /dev/pts/N -> link"
        assert banner.startswith("benchctl-sil: /dev/"), banner
        return banner.split()[1]

    def _wait_listening(self) -> None:
        deadline = time.monotonic() + START_S
        while True:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", self.port)) == 0:
                    return
            assert self.coordinator.poll() is None, (self.tmp / "coordinator.log").read_text()
            assert time.monotonic() < deadline, "labgrid-coordinator did not start"
            time.sleep(0.1)

    def client(self, *args: str, **env: str) -> subprocess.CompletedProcess[str]:
        """``labgrid-client -x <coordinator> ARGS`` (env: extra variables, e.g. LG_USERNAME)."""
        return subprocess.run([lab_tool("labgrid-client"), "-x", self.address, *args],
                              env=self.env(**env), capture_output=True, text=True,
                              timeout=START_S)

    def client_all(self, calls: list[list[str]]) -> None:
        """Several labgrid-client calls at once (each must succeed)."""
        procs = [subprocess.Popen([lab_tool("labgrid-client"), "-x", self.address, *a],
                                  env=self.env(), stdout=subprocess.PIPE,
                                  stderr=subprocess.STDOUT, text=True) for a in calls]
        for a, p in zip(calls, procs, strict=True):
            out, _ = p.communicate(timeout=START_S)
            assert p.returncode == 0, f"labgrid-client {' '.join(a)}: {out}"

    def listing(self) -> dict[str, Any]:
        """``benchctl ports --labgrid --json`` of this lab (in-process)."""
        from benchctl.commands.ports import labgrid_listing

        return labgrid_listing(self.address, 10.0)

    def holder(self, place: str) -> str | None:
        """Who holds *place* now (``host/user``), None if free."""
        for p in self.listing()["places"]:
            if p["place"] == place:
                return p["acquired_by"]
        raise AssertionError(f"no place {place}")

    def bench(self, folder: Path, i: int, *, place: str | None = None,
              coordinator: bool = True, timeout_s: float = 1.0) -> Path:
        """A bench config on place ``bench-<i>`` (the SIL profile of configs/sil.yaml;
        *timeout_s*: the port's reply timeout, s)."""
        data = yaml.safe_load((REPO / "configs" / "sil.yaml").read_text())
        name = place or self.places[i]
        lg: dict[str, Any] = {"place": name}
        if coordinator:
            lg["coordinator"] = self.address
        data["name"] = f"lab{i}" if place is None else f"lab-{place}"
        data["port"] = {"labgrid": lg, "timeout_s": timeout_s}
        path = folder / f"{data['name']}.bench.yaml"
        path.write_text(yaml.safe_dump(data, sort_keys=False))
        return path

    def close(self) -> None:
        for sil in self.sils:  # a stopped SIL would not see SIGTERM
            with contextlib.suppress(ProcessLookupError):
                os.kill(sil.pid, signal.SIGCONT)
        for proc in reversed(self.procs):
            _stop(proc)
        if self.power is not None:
            self.power.close()


def benchctl(tmp: Path, lab: Lab, *args: str | Path, timeout: float = CMD_S, **env: str
             ) -> subprocess.CompletedProcess[str]:
    """``python -m benchctl ARGS`` in *tmp* (not a TTY; lock dir ``tmp/locks`` unless env
    sets BENCHCTL_LOCK_DIR)."""
    return subprocess.run([sys.executable, "-m", "benchctl", *map(str, args)], cwd=tmp,
                          env=_env(tmp, lab, env), capture_output=True, text=True,
                          timeout=timeout)


def benchctl_all(tmp: Path, lab: Lab, calls: list[tuple[list[str | Path], dict[str, str]]]
                 ) -> list[subprocess.CompletedProcess[str]]:
    """Several ``benchctl`` commands at once ((args, extra environment) each); their results
    in order."""
    procs = [start_benchctl(tmp, lab, *args, **env) for args, env in calls]
    out = []
    for p in procs:
        stdout, stderr = p.communicate(timeout=CMD_S)
        out.append(subprocess.CompletedProcess(p.args, p.returncode, stdout, stderr))
    return out


def _env(tmp: Path, lab: Lab, env: dict[str, str]) -> dict[str, str]:
    e = lab.env(BENCHCTL_LOCK_DIR=str(tmp / "locks"))
    e["PYTHONPATH"] = str(REPO) + os.pathsep + e.get("PYTHONPATH", "")
    e.update(env)
    return e


def start_benchctl(tmp: Path, lab: Lab, *args: str | Path, **env: str
                   ) -> subprocess.Popen[str]:
    """``python -m benchctl ARGS`` in the background (stdout, stderr: pipes)."""
    return subprocess.Popen([sys.executable, "-m", "benchctl", *map(str, args)], cwd=tmp,
                            env=_env(tmp, lab, env), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


class OnTerminal:
    """``benchctl ARGS`` in its own session with a pseudo-terminal as its controlling
    terminal (as in an SSH login): :meth:`hang_up` closes the terminal's master side, and the
    kernel sends SIGHUP, exactly as when an SSH connection drops."""

    def __init__(self, tmp: Path, lab: Lab, *args: str | Path, **env: str) -> None:
        import fcntl
        import pty
        import termios

        master, slave = pty.openpty()

        def controlling_tty() -> None:  # in the child, after setsid
            fcntl.ioctl(slave, termios.TIOCSCTTY, 0)

        self.proc = subprocess.Popen(
            [sys.executable, "-m", "benchctl", *map(str, args)], cwd=tmp,
            env=_env(tmp, lab, env), stdin=slave, stdout=slave, stderr=slave,
            start_new_session=True, preexec_fn=controlling_tty)
        os.close(slave)
        self.master: int | None = master
        self.text = ""

    def wait_text(self, needle: str, timeout_s: float = CMD_S) -> str:
        """Read the terminal until *needle* appeared (bounded); everything read so far."""
        import select

        deadline = time.monotonic() + timeout_s
        while needle not in self.text:
            left = deadline - time.monotonic()
            assert left > 0 and self.master is not None, f"no {needle!r} in {self.text!r}"
            ready, _, _ = select.select([self.master], [], [], left)
            if ready:
                try:
                    chunk = os.read(self.master, 65536)
                except OSError:
                    chunk = b""
                assert chunk, f"terminal closed before {needle!r}: {self.text!r}"
                self.text += chunk.decode(errors="replace")
        return self.text

    def hang_up(self) -> None:
        if self.master is not None:
            os.close(self.master)
            self.master = None

    def close(self) -> None:
        self.hang_up()
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(STOP_S)


def wait_line(proc: subprocess.Popen[str], needle: str, *, stream: IO[str] | None = None,
              seen: list[str] | None = None) -> list[str]:
    """Read *proc*'s stdout (or *stream*) until a line contains *needle*; returns the lines
    read (also appended to *seen*). Ends when the line comes or the stream closes (a process
    that has not printed it within CMD_S s is killed, which closes it)."""
    src = stream or proc.stdout
    assert src is not None
    lines: list[str] = []
    watchdog = threading.Timer(CMD_S, proc.kill)  # a hung benchctl ends the wait (bound only)
    watchdog.start()
    try:
        for line in src:
            lines.append(line)
            if seen is not None:
                seen.append(line)
            if needle in line:
                return lines
    finally:
        watchdog.cancel()
    raise AssertionError(f"no line with {needle!r} in {lines}")


def journal(run_dir: Path) -> list[dict[str, Any]]:
    return [json.loads(x) for x in (run_dir / "journal.jsonl").read_text().splitlines() if x]


def who_am_i() -> str:
    """The labgrid identity (user/host) this test process acquires places as."""
    from benchctl.bench.labgrid import identity

    return identity()


def lab_on_loopback(tmp_path: Path, n: int, *, power: bool = False) -> Iterator[Lab]:
    """A :class:`Lab` of ``n`` benches in ``tmp_path/lab`` for a fixture: skipped (or failed,
    with BENCHCTL_REQUIRE_TOOLS) without labgrid; closed and the loop thread ended after."""
    require_lab()
    folder = tmp_path / "lab"
    folder.mkdir()
    lab = Lab(folder, n, power=power)
    try:
        yield lab
    finally:
        lab.close()
        end_loop_thread()
