"""The report's worker pool: results in order, errors raised in the parent, and no way for a
worker that dies or is killed (even while sending a result) to hang the parent.

``multiprocessing.pool.Pool.terminate()`` hangs forever when a worker is killed while it holds
the shared result queue's lock; the two-process raw decode left its pool that way whenever the
first half did not decode cleanly (seen: the suite stuck in
test_two_process_decode_equals_one_pass)."""

from __future__ import annotations

import os
import signal
import threading
import time

import numpy as np
import pytest

from benchctl.errors import Interrupted
from benchctl.report.compute import pool


def _square(x: int) -> int:
    return x * x


def _fail(x: int) -> int:
    raise ValueError(f"bad {x}")


def _die(_x: int) -> int:
    os._exit(3)


def _big(n: int) -> np.ndarray:
    return np.ones(n, dtype=np.float64)


def _sleep(s: float) -> float:
    time.sleep(s)
    return s


def test_map_keeps_order_and_reports_completion() -> None:
    seen: list[int] = []
    with pool.worker_pool(2) as workers:
        out = workers.map(_square, [(i,) for i in range(7)], lambda i, _v: seen.append(i))
    assert out == [i * i for i in range(7)]
    assert sorted(seen) == list(range(7))


def test_a_task_error_is_raised_in_the_parent() -> None:
    with pool.worker_pool(2) as workers, pytest.raises(ValueError, match="bad 1"):
        workers.map(_fail, [(1,)])


def test_a_worker_that_dies_is_an_error_not_a_hang() -> None:
    with pool.worker_pool(1) as workers, pytest.raises(pool.WorkerDied, match="exit code 3"):
        workers.map(_die, [(0,)])


def test_leaving_the_pool_while_a_worker_sends_a_large_result_returns() -> None:
    """The worker is still writing 80 MB into its pipe (nobody reads it) when the pool is
    left: close() kills it instead of waiting on anything it holds."""
    workers = pool.WorkerPool(1)
    proc = workers._workers[0][0]
    workers.start(_big, (10_000_000,))
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.is_alive():  # until it blocks in send
        if workers._workers[0][1].poll(0.05):
            break
    workers.close()
    assert not proc.is_alive() and proc.exitcode == -signal.SIGKILL


def test_a_signal_interrupts_the_wait_and_ends_the_workers() -> None:
    timer = threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGTERM))
    procs: list = []
    t0 = time.monotonic()
    with pytest.raises(Interrupted), pool.interrupt_on_signals():
        timer.start()
        with pool.worker_pool(1) as workers:
            procs = [p for p, _ in workers._workers]
            workers.map(_sleep, [(30.0,)])
    timer.join()
    assert procs and all(not p.is_alive() for p in procs)
    assert time.monotonic() - t0 < 25  # well before the 30 s task: the wait was interrupted
