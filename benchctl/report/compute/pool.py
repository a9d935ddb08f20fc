"""Worker processes of the report that never outlive it, and signals that stop it cleanly.

:func:`worker_pool` forks a :mod:`multiprocessing` pool whose workers ignore SIGINT (the
parent handles Ctrl-C), die with the default action on SIGTERM, and on Linux are killed by the
kernel when the parent dies for any reason (``PR_SET_PDEATHSIG``). Leaving the pool (normally
or by an exception such as :class:`benchctl.errors.Interrupted`) terminates and reaps every
worker. :func:`interrupt_on_signals` turns SIGINT/SIGTERM into Interrupted in the main thread,
so the ``finally`` blocks run (workers ended, temporary files removed) and the exit code is 130.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing as mp
import multiprocessing.pool
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterable, Iterator
from types import FrameType
from typing import Any

from benchctl.errors import Interrupted

#: How often the parent wakes up while waiting for results (signals are handled then), s.
POLL_S = 0.2
_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    if not sys.platform.startswith("linux"):
        return
    with contextlib.suppress(OSError, AttributeError):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)


def _init_worker(parent: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent()
    if os.getppid() != parent:  # the parent died before the death signal was armed
        os._exit(1)


@contextlib.contextmanager
def worker_pool(processes: int) -> Iterator[multiprocessing.pool.Pool]:
    """A pool of *processes* forked workers, all terminated and reaped on exit."""
    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context()
    pool = ctx.Pool(processes, initializer=_init_worker, initargs=(os.getpid(),))
    try:
        yield pool
    finally:
        pool.terminate()
        pool.join()


#: Signals received inside :func:`interrupt_on_signals` (also when the exception raised by the
#: handler was swallowed, e.g. inside a finaliser): :func:`check_interrupted` raises again.
_received: list[str] = []


def check_interrupted() -> None:
    """Raise Interrupted if a signal arrived inside :func:`interrupt_on_signals`."""
    if _received:
        raise Interrupted(_message(_received[0]))


def _message(name: str) -> str:
    return (f"interrupted by {name} before the report was finished (report.html, report.json "
            "and summary.csv are all still the earlier ones, or all new)")


def wait(result: multiprocessing.pool.AsyncResult, poll_s: float = POLL_S) -> Any:
    """The value of *result*, waking up every *poll_s* s so signal handlers run."""
    while True:
        check_interrupted()
        try:
            return result.get(poll_s)
        except mp.TimeoutError:
            continue


def starmap(pool: multiprocessing.pool.Pool, func: Callable[..., Any],
            args: Iterable[tuple[Any, ...]]) -> list[Any]:
    """``pool.starmap`` that stays interruptible (one task per item, results in order)."""
    return list(wait(pool.starmap_async(func, list(args), chunksize=1)))


@contextlib.contextmanager
def interrupt_on_signals() -> Iterator[None]:
    """SIGINT/SIGTERM raise Interrupted (exit 130) in the main thread while inside."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: FrameType | None) -> None:
        name = signal.Signals(signum).name
        _received.append(name)
        raise Interrupted(_message(name))

    saved = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    _received.clear()
    try:
        yield
        check_interrupted()
    finally:
        for s, h in saved.items():
            signal.signal(s, h)
        _received.clear()
