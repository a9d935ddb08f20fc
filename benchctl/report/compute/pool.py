"""Worker processes of the report that never outlive it, and signals that stop it cleanly.

:func:`worker_pool` forks worker processes that ignore SIGINT (the parent handles Ctrl-C), die
with the default action on SIGTERM, and on Linux are killed by the kernel when the parent dies
for any reason (``PR_SET_PDEATHSIG``). Each worker has a pipe of its own: unlike
:class:`multiprocessing.pool.Pool`, whose ``terminate()`` hangs forever when a worker is killed
while it holds the shared result queue's lock (e.g. while sending a large result), nothing the
parent waits on can be held by a worker. Leaving the pool (normally or by an exception such as
:class:`benchctl.errors.Interrupted`) kills and reaps every worker.
:func:`interrupt_on_signals` turns SIGINT/SIGTERM into Interrupted in the main thread, so the
``finally`` blocks run (workers ended, temporary files removed) and the exit code is 130.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing as mp
import os
import pickle
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from multiprocessing.connection import Connection, wait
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


#: how long (s) a worker whose pipe closed is waited for, to report its exit code
REAP_S = 5.0


class WorkerDied(RuntimeError):
    """A worker process ended (killed, out of memory) before returning its task's result."""


def _worker_main(conn: Connection, siblings: list[Connection], parent: int) -> None:
    """A worker's loop: ``(func, args)`` in, ``(ok, value)`` out, over its own pipe."""
    for c in siblings:  # the parent's ends of earlier workers' pipes, inherited by the fork
        c.close()
    _init_worker(parent)
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        func, args = task
        try:
            reply: tuple[bool, Any] = (True, func(*args))
        except BaseException as exc:  # sent back and raised in the parent
            reply = (False, exc)
        try:
            conn.send(reply)
        except (pickle.PicklingError, TypeError, AttributeError) as exc:
            conn.send((False, RuntimeError(f"a worker's result could not be sent: {exc}")))


class WorkerPool:
    """*processes* forked workers, each with a pipe of its own (no shared queue, lock or
    thread): a worker killed at any moment, even while sending a result, can never block the
    parent, and leaving the pool kills every worker at once. Tasks are handed out in the order
    they are started, one at a time to each idle worker; the parent waits on the pipes with a
    timeout (:data:`POLL_S`), so signal handlers run while it waits."""

    def __init__(self, processes: int) -> None:
        ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context()
        self._workers: list[tuple[Any, Connection]] = []
        ends: list[Connection] = []
        for _ in range(processes):
            mine, theirs = ctx.Pipe(duplex=True)
            proc = ctx.Process(target=_worker_main, args=(theirs, list(ends), os.getpid()),
                               daemon=True)
            proc.start()
            theirs.close()
            ends.append(mine)
            self._workers.append((proc, mine))
        self._queue: list[tuple[int, Callable[..., Any], tuple[Any, ...]]] = []
        self._busy: dict[int, int] = {}  # worker index -> task id
        self._done: dict[int, tuple[bool, Any]] = {}
        self._next = 0

    def start(self, func: Callable[..., Any], args: tuple[Any, ...]) -> int:
        """Queue ``func(*args)``; returns the task id for :meth:`result`."""
        task = self._next
        self._next += 1
        self._queue.append((task, func, args))
        self._dispatch()
        return task

    def _dispatch(self) -> None:
        for w, (_, conn) in enumerate(self._workers):
            if w not in self._busy and self._queue:
                task, func, args = self._queue.pop(0)
                conn.send((func, args))
                self._busy[w] = task

    def _poll(self, timeout: float) -> list[int]:
        """Wait up to ``timeout`` s; the ids of the tasks that finished."""
        busy = [self._workers[w] for w in self._busy]
        ready = set(wait([c for _, c in busy] + [p.sentinel for p, _ in busy], timeout))
        finished = []
        for w in list(self._busy):
            proc, conn = self._workers[w]
            if conn not in ready and proc.sentinel not in ready:
                continue
            try:
                reply = conn.recv()
            except (EOFError, OSError):
                # its pipe can close before the process is reaped: wait (bounded) for the code
                proc.join(REAP_S)
                raise WorkerDied(f"a report worker process ended (exit code {proc.exitcode}) "
                                 "before finishing its task") from None
            task = self._busy.pop(w)
            self._done[task] = reply
            finished.append(task)
        self._dispatch()
        return finished

    def result(self, task: int) -> Any:
        """The value of ``task`` (waits; its exception is raised here)."""
        while task not in self._done:
            check_interrupted()
            self._poll(POLL_S)
        ok, value = self._done.pop(task)
        if not ok:
            raise value
        return value

    def map(self, func: Callable[..., Any], argsets: Sequence[tuple[Any, ...]],
            done: Callable[[int, Any], None] | None = None) -> list[Any]:
        """``[func(*a) for a in argsets]`` in the workers, results in order; ``done(i,
        result)`` is called in this process as each task finishes (completion order). A
        task's exception is raised here; a worker that dies raises :class:`WorkerDied`."""
        tasks = [self.start(func, a) for a in argsets]
        index = {task: i for i, task in enumerate(tasks)}
        results: list[Any] = [None] * len(tasks)
        left = set(tasks)
        while left:
            check_interrupted()
            for task in self._poll(POLL_S):
                if task in left:
                    left.discard(task)
                    results[index[task]] = value = self.result(task)
                    if done is not None:
                        done(index[task], value)
        return results

    def close(self) -> None:
        """End every worker now (SIGKILL) and reap it."""
        for proc, conn in self._workers:
            with contextlib.suppress(OSError, AttributeError):
                proc.kill()
            conn.close()
        for proc, _ in self._workers:
            proc.join()
        self._workers = []


@contextlib.contextmanager
def worker_pool(processes: int) -> Iterator[WorkerPool]:
    """A :class:`WorkerPool` of *processes* forked workers, all killed and reaped on exit
    (normally or by an exception such as :class:`benchctl.errors.Interrupted`)."""
    workers = WorkerPool(processes)
    try:
        yield workers
    finally:
        workers.close()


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
