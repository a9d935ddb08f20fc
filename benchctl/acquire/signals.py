"""SIGINT, SIGTERM and SIGHUP for the commands that hold a bench (``run``, ``probe``,
``calibrate``): installed before any work.

SIGHUP is what a dropped SSH session (or a closed terminal) sends; it is handled exactly like
SIGTERM, so the bench lock and the labgrid place are released and the journal closes with
``campaign_end`` instead of the process dying with the place still acquired. Its terminal is
gone then (writing to it fails with EIO): :func:`mute_hung_up` points standard output and
error at /dev/null when they are such a terminal, so that the last messages and the
interpreter's final flush cannot turn the clean stop into a crash.

``benchctl run`` handles them by flags only (no printing, no journal writes, no exception
inside library code), so a signal during loading, locking or the resume scan is never
swallowed: the main thread checks :meth:`Signals.check` between steps and stops with
:class:`benchctl.errors.Interrupted` (exit 130) before any run starts; during the runs the stop
event ends the stream in flight and any wait (a retry's backoff, a labgrid coordinator that
does not answer, an outage). ``probe`` and ``calibrate`` have no stream to stop cleanly: with
``raise_in_main=True`` the first signal raises Interrupted in the main thread, and the stack
unwinds through the releases. A second signal kills the process at once (``run``).

``kill -9`` (SIGKILL) cannot be handled: see docs/automation.md for what a later run or
``--resume`` does with the bench lock and labgrid place it leaves.
"""

from __future__ import annotations

import os
import signal
import threading
from types import FrameType
from typing import Any

from benchctl.errors import Interrupted

SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def mute_hung_up() -> list[int]:
    """Point fd 1 and 2 at /dev/null when writing to them fails (a hung-up terminal answers
    even an empty write with EIO); returns the fds muted."""
    muted = []
    for fd in (1, 2):
        try:
            os.write(fd, b"")
        except OSError:
            try:
                null = os.open(os.devnull, os.O_WRONLY)
                os.dup2(null, fd)
                os.close(null)
                muted.append(fd)
            except OSError:
                pass
    return muted


class Signals:
    """SIGINT/SIGTERM/SIGHUP set the stop event (main thread only); a second one is fatal.
    With *raise_in_main*, the first one also raises Interrupted where the main thread is."""

    def __init__(self, stop: threading.Event, *, raise_in_main: bool = False) -> None:
        self.stop = stop
        self.raise_in_main = raise_in_main
        self.received: str | None = None
        self.saved: dict[int, Any] = {}
        self._announced = False

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        if self.stop.is_set() and self.received is not None:
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        self.received = signal.Signals(signum).name
        self.stop.set()
        if signum == signal.SIGHUP:
            mute_hung_up()
        if self.raise_in_main:
            raise Interrupted(f"interrupted by {self.received}")

    def note(self) -> str | None:
        """The note about the signal, once (None before a signal or after the first call)."""
        if self.received is None or self._announced:
            return None
        self._announced = True
        return f"{self.received} received: stopping the current run (send again to kill)"

    def check(self, where: str) -> None:
        """Raise Interrupted (exit 130) if a signal arrived; *where*: the step it stopped."""
        if self.received is not None:
            raise Interrupted(f"interrupted by {self.received} {where}; no run was started")

    def __enter__(self) -> Signals:
        if threading.current_thread() is threading.main_thread():
            for s in SIGNALS:
                self.saved[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        for s, h in self.saved.items():
            signal.signal(s, h)
