"""Talking to labgrid's coordinator: one short client session per request, on one private
event-loop thread.

A bench config may name a labgrid *place* instead of a port URL
(``port: {labgrid: {place: bench-3, coordinator: host:port}}``, see
:class:`benchctl.bench.config.LabgridPort`). The labgrid coordinator (``labgrid-coordinator``,
gRPC) knows every place, its resource matches and who has acquired it; the exporters on the
bench hosts publish their serial ports as ``NetworkSerialPort`` resources served by ser2net
(RFC 2217) while the place is acquired. This module talks to the coordinator through
labgrid's own client (:class:`labgrid.remote.client.ClientSession`), one short session per
operation (:func:`with_session`), all on one private event-loop thread, so benchctl's worker
threads can ask concurrently; a wait for the coordinator ends within 0.05 s of a stop event
(:class:`benchctl.errors.Interrupted`, exit 130), however long the coordinator stays silent.
:mod:`benchctl.bench.labgrid.lab` reads places and resources, :mod:`.places` acquires,
resolves and releases, :mod:`.reserve` waits for reservations, :mod:`.watch` watches a held
place during a campaign, :mod:`.hold` holds the places over a command. The identity of an
acquisition is labgrid's ``host/user`` (:func:`identity`: ``$LG_HOSTNAME``/``$LG_USERNAME``
as labgrid reads them).

labgrid 26's ClientSession offers acquire, release-from, allow, reserve, cancel-reservation
and power as the commands of ``labgrid-client``: they read an argparse namespace and print
their outcome. benchctl calls them with a namespace of its own (:func:`command`) and routes
the ``print`` of ``labgrid.remote.client`` into a per-task collector (:func:`_quiet_print`),
so nothing reaches stdout (``--json`` stays one document; ``reserve --shell`` prints the
token, which is read from there). Two requests have no client command that returns their
answer, and go through the session's own gRPC stub, read with labgrid's own
:class:`labgrid.remote.common.Reservation`: polling a reservation (the client's wait has no
bound) and listing the reservations (the client only prints them).

labgrid is optional (``pip install 'benchctl[labgrid]'``), imported only when the coordinator
is asked (without it: BenchUnavailable, exit 3, naming the extra). Its client logs through the
root logger; a root logger without handlers gets a NullHandler (benchctl reports every failure
itself, in one line).
"""

from __future__ import annotations

import argparse
import asyncio
import concurrent.futures
import contextlib
import contextvars
import getpass
import logging
import os
import socket
import threading
import time
from collections.abc import Awaitable, Callable
from typing import Any, TypeVar

from benchctl.errors import BenchUnavailable, Interrupted, UserError

T = TypeVar("T")

EXTRA_HINT = "pip install 'benchctl[labgrid]'"
#: Poll interval while waiting for the exporter to publish its ser2net port, s.
POLL_S = 0.1
#: How often a caller waiting on the coordinator looks at its stop event, s.
STOP_POLL_S = 0.05


class CoordinatorAway(BenchUnavailable):
    """The coordinator cannot be reached or does not answer in time (exit 3 before a
    campaign; during one a pause: :mod:`benchctl.bench.labgrid.watch`)."""


def identity() -> str:
    """``host/user`` as labgrid records an acquisition (``$LG_HOSTNAME``, ``$LG_USERNAME``)."""
    host = os.environ.get("LG_HOSTNAME") or socket.gethostname()
    user = os.environ.get("LG_USERNAME") or getpass.getuser()
    return f"{host}/{user}"


def client_module() -> Any:
    """labgrid's client module; BenchUnavailable (one line naming the extra) without it."""
    try:
        from labgrid.remote import client
    except ImportError as exc:
        missing = getattr(exc, "name", None) or "labgrid"
        raise BenchUnavailable(
            f"labgrid benches need labgrid, which is not installed ({missing} cannot be "
            f"imported): {EXTRA_HINT}") from None
    root = logging.getLogger()
    if not root.handlers:  # labgrid's logging.error() would otherwise basicConfig() stderr
        root.addHandler(logging.NullHandler())
    if getattr(client, "print", None) is not _quiet_print:
        client.print = _quiet_print  # labgrid-client's console text: see the module docstring
    return client


#: The lines labgrid's client commands printed in the current task (None: not collecting).
_printed: contextvars.ContextVar[list[str] | None] = contextvars.ContextVar(
    "benchctl_labgrid_printed", default=None)


def _quiet_print(*args: Any, **kwargs: Any) -> None:
    """``print`` for labgrid.remote.client: collected per asyncio task, never on stdout."""
    text = kwargs.get("sep", " ").join(str(a) for a in args)
    lines = _printed.get()
    if lines is not None:
        lines.append(text)
    else:
        logging.getLogger("benchctl.labgrid").debug("labgrid-client: %s", text)


async def command(session: Any, cmd: str, /, **args: Any) -> list[str]:
    """Run ClientSession command *cmd* (``acquire``, ``release_from``, ``allow``,
    ``cancel_reservation``, ``power`` …) with ``args`` as its argparse namespace; returns
    what it printed. labgrid's own errors (``labgrid.remote.client.Error``) propagate."""
    lines: list[str] = []
    token = _printed.set(lines)
    try:
        session.args = argparse.Namespace(**args)
        result = getattr(session, cmd)()
        if asyncio.iscoroutine(result):
            await result
    finally:
        _printed.reset(token)
    return lines


def detail(exc: BaseException) -> str:
    """One line from an exception (a gRPC error's ``details()``, else its text)."""
    details = getattr(exc, "details", None)
    text = details() if callable(details) else None
    return " ".join(str(text or exc).split()) or type(exc).__name__


# ------------------------------------------------------------------ the event-loop thread

_loop_lock = threading.Lock()
_loop: asyncio.AbstractEventLoop | None = None
_thread: threading.Thread | None = None
#: Longest wait for the loop thread to end in :func:`shutdown`, s.
SHUTDOWN_S = 5.0


def _event_loop() -> asyncio.AbstractEventLoop:
    """The private loop (started on first use, in a daemon thread, until :func:`shutdown`)."""
    global _loop, _thread
    with _loop_lock:
        if _loop is None or _loop.is_closed():
            loop = asyncio.new_event_loop()
            _thread = threading.Thread(target=loop.run_forever, name="benchctl-labgrid",
                                       daemon=True)
            _thread.start()
            _loop = loop
        return _loop


def shutdown() -> None:
    """End the private loop and its thread ("benchctl-labgrid"): cancel what still runs on
    it (a session abandoned after a stop), wait ≤ SHUTDOWN_S s for the thread, close the
    loop. The next request starts a new one. For a process that goes on after asking the
    coordinator (the tests: the labgrid tests' fixtures); a command-line process just exits
    (the thread is a daemon)."""
    global _loop, _thread
    with _loop_lock:
        loop, thread, _loop, _thread = _loop, _thread, None, None
    if loop is None or loop.is_closed():
        return

    async def cancel_all() -> None:
        me = asyncio.current_task()
        tasks = [t for t in asyncio.all_tasks() if t is not me]
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        await loop.shutdown_asyncgens()

    if thread is not None and thread.is_alive():
        with contextlib.suppress(Exception):
            asyncio.run_coroutine_threadsafe(cancel_all(), loop).result(SHUTDOWN_S)
        loop.call_soon_threadsafe(loop.stop)
        thread.join(SHUTDOWN_S)
    if thread is None or not thread.is_alive():
        loop.close()


def with_session(address: str, op: Callable[[Any], Awaitable[T]], timeout_s: float,
                 stop: threading.Event | None = None) -> T:
    """Run ``op(session)`` with a fresh ClientSession to *address* (timeouts in s: the
    connection, then the operation); every failure is a one-line UserError (an unreachable
    or silent coordinator: :class:`CoordinatorAway`). When *stop* is set while waiting, the
    session is cancelled and :class:`Interrupted` (exit 130) raised at once."""
    client = client_module()

    async def main() -> T:
        session = client.ClientSession(address, asyncio.get_running_loop())
        try:
            try:
                await asyncio.wait_for(session.start(), timeout_s)
            except TimeoutError:
                raise CoordinatorAway(f"labgrid coordinator {address} did not answer within "
                                      f"{timeout_s:g} s") from None
            except client.Error:
                raise CoordinatorAway(
                    f"cannot reach the labgrid coordinator at {address} (is labgrid-coordinator "
                    "running there? set port.labgrid.coordinator or LG_COORDINATOR)") from None
            try:
                return await asyncio.wait_for(op(session), timeout_s)
            except TimeoutError:
                raise CoordinatorAway(f"labgrid coordinator {address}: no reply within "
                                      f"{timeout_s:g} s") from None
            except client.Error as exc:  # labgrid's own one-line errors (UserError …)
                if session.stopping.is_set():
                    raise CoordinatorAway(f"labgrid coordinator {address} went away "
                                          f"({detail(exc)})") from None
                raise BenchUnavailable(f"labgrid coordinator {address}: {detail(exc)}") from None
        finally:
            with contextlib.suppress(Exception):
                await session.stop()
            with contextlib.suppress(Exception):
                await session.close()

    fut = asyncio.run_coroutine_threadsafe(main(), _event_loop())
    deadline = time.monotonic() + 3 * timeout_s + 5
    try:
        while True:
            try:
                return fut.result(STOP_POLL_S)
            except concurrent.futures.TimeoutError:
                pass
            if stop is not None and stop.is_set():
                fut.cancel()
                raise Interrupted(f"interrupted while waiting for the labgrid coordinator "
                                  f"{address}")
            if time.monotonic() >= deadline:
                fut.cancel()
                raise CoordinatorAway(f"labgrid coordinator {address}: no reply within "
                                      f"{timeout_s:g} s")
    except BaseException as exc:
        fut.cancel()  # also when a signal handler raised Interrupted in this thread
        if isinstance(exc, UserError) or not isinstance(exc, Exception):
            raise
        if isinstance(exc, concurrent.futures.CancelledError):
            raise Interrupted(f"interrupted while waiting for the labgrid coordinator "
                              f"{address}") from None
        raise BenchUnavailable(f"labgrid coordinator {address}: {type(exc).__name__}: "
                               f"{detail(exc)}") from exc
