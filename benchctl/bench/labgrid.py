"""labgrid's coordinator as benchctl sees it: sessions, places, serial resources.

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
:func:`lab_listing` lists places (free / reserved / acquired by whom) and resources;
:mod:`benchctl.bench.places` acquires, resolves and releases. The identity of an acquisition
is labgrid's ``host/user`` (:func:`identity`: ``$LG_HOSTNAME``/``$LG_USERNAME`` as labgrid
reads them).

labgrid 26's ClientSession offers acquire, release, allow, reservation cancel and power as the
commands of ``labgrid-client``: they read an argparse namespace and print their outcome.
benchctl calls them with a namespace of its own (:func:`command`) and routes the ``print`` of
``labgrid.remote.client`` into a per-task collector (:func:`_quiet_print`), so nothing reaches
stdout (``--json`` stays one document). Creating and polling a reservation, which the client
offers only as printing commands that do not return the token, are the session's requests
with labgrid's own :class:`labgrid.remote.common.Reservation`.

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
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any, TypeVar

from benchctl.bench.config import coordinator_address
from benchctl.errors import BenchUnavailable, Interrupted, UserError

T = TypeVar("T")

EXTRA_HINT = "pip install 'benchctl[labgrid]'"
#: Poll interval while waiting for the exporter to publish its ser2net port, s.
POLL_S = 0.1
#: How often a caller waiting on the coordinator looks at its stop event, s.
STOP_POLL_S = 0.05


class CoordinatorAway(BenchUnavailable):
    """The coordinator cannot be reached or does not answer in time (exit 3 before a
    campaign; during one a pause: :mod:`benchctl.bench.lab_watch`)."""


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


# ------------------------------------------------------------------ snapshots of the lab


@dataclass(frozen=True)
class SerialResource:
    """One exported resource as the coordinator publishes it (``NetworkSerialPort``: the
    exporter's ser2net; ``port`` is None until a place acquiring it makes ser2net start)."""

    path: tuple[str, str, str, str]  # exporter, group, class, name
    avail: bool
    acquired: str | None  # the place that holds it
    params: dict[str, Any]

    @property
    def exporter(self) -> str:
        return self.path[0]

    @property
    def name(self) -> str:
        return "/".join(self.path)

    @property
    def url(self) -> str | None:
        """The pyserial URL as labgrid's own SerialDriver builds it:
        ``rfc2217://host:port?ign_set_control`` (ser2net does not answer a SET-CONTROL it
        cannot apply, e.g. DTR on a pty), ``socket://host:port`` for protocol raw; None while
        the exporter has not published a port."""
        host, port = self.params.get("host"), self.params.get("port")
        if not host or not port:
            return None
        if self.params.get("protocol") == "raw":
            return f"socket://{host}:{port}"
        return f"rfc2217://{host}:{port}?ign_set_control"

    def as_dict(self) -> dict[str, Any]:
        extra = self.params.get("extra") or {}
        return {"resource": self.name, "exporter": self.exporter, "cls": self.path[2],
                "avail": self.avail, "acquired": self.acquired, "url": self.url,
                "serial": extra.get("path"), "speed": self.params.get("speed")}


#: Resource classes labgrid's ``power`` command drives (``labgrid-client power cycle``).
POWER_CLASSES = ("NetworkPowerPort", "NetworkUSBPowerPort", "NetworkSiSPMPowerPort",
                 "PDUDaemonPort", "TasmotaPowerPort", "NetworkYKUSHPowerPort")


@dataclass(frozen=True)
class Reserved:
    """A labgrid reservation (``labgrid-client reserve``): its token, owner (``host/user``),
    state (waiting, allocated, acquired, expired, invalid), tag filter and allocated place."""

    token: str
    owner: str
    state: str
    filters: dict[str, str]
    place: str | None

    def as_dict(self) -> dict[str, Any]:
        return {"token": self.token, "owner": self.owner, "state": self.state,
                "filters": dict(self.filters), "place": self.place}


def reservation_of(pb2: Any) -> Reserved:
    """A coordinator's Reservation message through labgrid's own Reservation type."""
    from labgrid.remote.common import Reservation

    res = Reservation.from_pb2(pb2)
    places = [p for group in res.allocations.values() for p in group]
    return Reserved(res.token, res.owner, res.state.name, dict(res.filters.get("main", {})),
                    places[0] if places else None)


async def reservations(session: Any) -> dict[str, Reserved]:
    """Every reservation the coordinator knows, by token."""
    from labgrid.remote.generated import labgrid_coordinator_pb2 as pb

    reply = await session.stub.GetReservations(pb.GetReservationsRequest())
    return {r.token: r for r in map(reservation_of, reply.reservations)}


@dataclass(frozen=True)
class PlaceInfo:
    """A place: who holds it (``host/user`` or None), since when (``changed``, epoch s), whom
    the holder allowed (``allowed``), the reservation it is allocated to (None: none), its
    tags, matches, the serial resources it matches (or, while acquired, holds) and the names
    of its power resources (:data:`POWER_CLASSES`)."""

    name: str
    acquired: str | None
    changed: float
    comment: str
    matches: tuple[str, ...]
    serial: tuple[tuple[str, SerialResource | None], ...]  # (rename or name, resource)
    allowed: tuple[str, ...] = ()
    reservation: Reserved | None = None
    tags: tuple[tuple[str, str], ...] = ()
    power: tuple[str, ...] = ()

    def since(self) -> str:
        return datetime.fromtimestamp(self.changed, UTC).strftime("%Y-%m-%dT%H:%M:%SZ")

    def usable_by(self, me: str) -> bool:
        """Acquired by *me*, or by somebody who allowed *me* (``labgrid-client allow``)."""
        return self.acquired == me or (self.acquired is not None and me in self.allowed)

    def reserved_for_other(self, me: str, token: str | None) -> bool:
        """Allocated to a reservation that is neither *token* nor owned by *me*."""
        r = self.reservation
        return r is not None and r.token != token and r.owner != me

    def state(self) -> str:
        return ("acquired" if self.acquired else "reserved" if self.reservation else "free")

    def as_dict(self) -> dict[str, Any]:
        return {"place": self.name, "state": self.state(),
                "acquired_by": self.acquired, "allowed": list(self.allowed),
                "reservation": self.reservation.as_dict() if self.reservation else None,
                "changed": self.since(), "comment": self.comment, "tags": dict(self.tags),
                "matches": list(self.matches), "power": list(self.power),
                "serial_ports": [{"name": n, **(r.as_dict() if r else {"avail": False})}
                                 for n, r in self.serial]}


def resources_of(session: Any) -> dict[tuple[str, str, str, str], SerialResource]:
    out = {}
    for exporter, groups in session.resources.items():
        for group, entries in groups.items():
            for name, entry in entries.items():
                if not entry.data:  # deleted (exporter gone)
                    continue
                path = (exporter, group, entry.cls, name)
                out[path] = SerialResource(path, bool(entry.avail), entry.acquired,
                                           dict(entry.params or {}))
    return out


def place_info(place: Any, resources: dict[tuple[str, str, str, str], SerialResource],
               reserved: dict[str, Reserved] | None = None) -> PlaceInfo:
    """The place with its NetworkSerialPorts: the acquired ones (None if the exporter is gone)
    while acquired, else every matching one; *reserved*: the coordinator's reservations (the
    place's allocation is looked up there; unknown tokens are shown with owner '?')."""
    if place.acquired:
        paths = [tuple(p) for p in place.acquired_resources]
    else:
        paths = [p for p in resources if place.getmatch(p) is not None]
    serial = []
    power = []
    for p in sorted(paths):
        match = place.getmatch(p)
        label = (match.rename if match is not None and match.rename else p[3])
        if p[2] in POWER_CLASSES:
            power.append(label)
        if p[2] == "NetworkSerialPort":
            serial.append((label, resources.get(p)))
    token = getattr(place, "reservation", None)
    res = None
    if token:
        res = (reserved or {}).get(token) or Reserved(token, "?", "allocated", {}, place.name)
    return PlaceInfo(place.name, place.acquired or None, float(place.changed),
                     place.comment or "", tuple(str(m) for m in place.matches), tuple(serial),
                     tuple(sorted(getattr(place, "allowed", ()) or ())), res,
                     tuple(sorted((getattr(place, "tags", None) or {}).items())), tuple(power))


def lab_listing(coordinator: str | None = None, timeout_s: float = 10.0
                ) -> tuple[str, list[PlaceInfo], list[SerialResource], list[Reserved]]:
    """(coordinator address, every place, every resource, every reservation) for
    ``benchctl ports --labgrid``."""
    address = coordinator_address(coordinator)

    async def op(session: Any) -> tuple[list[PlaceInfo], list[SerialResource], list[Reserved]]:
        res = resources_of(session)
        booked = await reservations(session)
        places = [place_info(p, res, booked) for _, p in sorted(session.places.items())]
        return places, [res[k] for k in sorted(res)], [booked[k] for k in sorted(booked)]

    places, resources, booked = with_session(address, op, timeout_s)
    return address, places, resources, booked
