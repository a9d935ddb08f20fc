"""labgrid places, one request at a time: acquire, resolve the serial port, release, and the
reservation requests; :mod:`benchctl.bench.labgrid.hold` holds places over a whole command.

:func:`acquire_place` acquires a place as labgrid's ``host/user`` (:func:`identity`), refusing
(exit 3, naming them) a place acquired by or reserved for somebody else; a place acquired by
somebody who allowed this identity (``labgrid-client allow host/user``) is used as it is and
left to its holder; ``reuse`` takes over a place this identity still holds (``--resume`` after
a ``kill -9``). :func:`held_message` tells a place held by this identity apart by the bench
lock: a benchctl running here (named by pid), or nobody benchctl can see (a killed benchctl,
labgrid-client, another lock directory).

:func:`serial_url` is asked at every open of the port (the first connect and each retry), so
a restarted exporter (new ser2net port) is found again, and a place somebody took away is
noticed before the port is used.
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
import time
from datetime import UTC, datetime
from typing import Any

from benchctl.bench.config import LabgridPort, coordinator_address, labgrid_from_url
from benchctl.bench.labgrid.client import (
    POLL_S,
    client_module,
    command,
    detail,
    identity,
    with_session,
)
from benchctl.bench.labgrid.lab import (
    PlaceInfo,
    Reserved,
    SerialResource,
    place_info,
    reservation_of,
    reservations,
    resources_of,
)
from benchctl.bench.locking import holder_of, lock_dir
from benchctl.errors import BenchLocked, BenchUnavailable

#: Longest wait for the coordinator when undoing an acquisition that a signal interrupted, s
#: (a fresh client session: 0.5 s was too short on a loaded machine and leaked the place; a
#: second signal still ends benchctl at once)
INTERRUPTED_RELEASE_S = 10.0


def parse_url(url: str) -> LabgridPort:
    """``labgrid://[host:port]/place[?resource=name]`` -> LabgridPort (the pseudo-URL of a
    labgrid bench: :meth:`benchctl.bench.config.BenchConfig.resolved_url`)."""
    fields = labgrid_from_url(url)
    if not url.lower().startswith("labgrid:") or not fields["place"] or "/" in fields["place"]:
        raise BenchUnavailable(f"{url}: not a labgrid place URL "
                               "(expected labgrid://[host:port]/place[?resource=name])")
    return LabgridPort(**fields)


def labgrid_version() -> str | None:
    """The installed labgrid's version, None if it is not installed."""
    import importlib.metadata

    try:
        return importlib.metadata.version("labgrid")
    except importlib.metadata.PackageNotFoundError:
        return None


def get_place(session: Any, name: str, address: str) -> Any:
    """The place called *name* (exactly) on the session's coordinator."""
    place = session.places.get(name)
    if place is None:
        known = ", ".join(sorted(session.places)) or "none"
        raise BenchUnavailable(f"labgrid place '{name}' does not exist on coordinator "
                               f"{address} (places: {known})")
    return place


async def snapshot(session: Any, name: str, address: str) -> PlaceInfo:
    """The place *name* now, with its reservation (BenchUnavailable if it does not exist)."""
    return place_info(get_place(session, name, address), resources_of(session),
                      await reservations(session))


def pick_serial(info: PlaceInfo, spec: LabgridPort,
                address: str) -> tuple[str, SerialResource | None]:
    """The place's serial port (by ``spec.resource`` when it has several)."""
    where = f"labgrid place '{spec.place}' on {address}"
    ports = [(label, res) for label, res in info.serial
             if spec.resource is None or spec.resource == label
             or (res is not None and spec.resource == res.path[3])]
    if not ports:
        want = f" named '{spec.resource}'" if spec.resource else ""
        raise BenchUnavailable(f"{where} has no NetworkSerialPort{want} (matches: "
                               f"{', '.join(info.matches) or 'none'}; is its exporter running?)")
    if len(ports) > 1:
        raise BenchUnavailable(f"{where} has {len(ports)} serial ports "
                               f"({', '.join(n for n, _ in ports)}): set port.labgrid.resource")
    return ports[0]


def held_message(spec: LabgridPort, address: str, info: PlaceInfo, me: str) -> str:
    """Why a place cannot be used: who holds or reserved it, and what to do (one line).

    A place held by this very identity is told apart by the bench lock of this host's lock
    directory: a running benchctl holds it (named by pid), else nobody that benchctl can see."""
    base = f"labgrid place '{spec.place}' on coordinator {address} is "
    if info.acquired == me:
        holder = holder_of(spec.url(address))
        if holder:
            return (base + f"acquired by you ({me}, since {info.since()}) for the benchctl "
                    f"running as pid {holder.get('pid')} (since {holder.get('started')}, "
                    f"bench '{holder.get('bench')}'); wait until it ends, or stop it")
        return (base + f"acquired by you ({me}, since {info.since()}) but not by a benchctl "
                f"that uses lock directory {lock_dir()}: by labgrid-client, by a benchctl "
                "with another lock directory or on another host named the same, or by one "
                "that was killed (kill -9 leaves its place acquired); continue a killed "
                f"campaign with --resume, or release it: labgrid-client -x {address} -p "
                f"{spec.place} release")
    if info.acquired:
        return (base + f"acquired by {info.acquired} (since {info.since()}); wait until it "
                f"is released (benchctl run --wait S, or labgrid-client -x {address} who)")
    r = info.reservation
    assert r is not None
    return (base + f"reserved for {r.owner} (reservation {r.token}, {r.state}); wait for it "
            f"(benchctl run --wait S) or use that reservation (LG_TOKEN={r.token})")


def _record(spec: LabgridPort, address: str, me: str, res: SerialResource,
            info: PlaceInfo, *, reused: bool, allowed: bool) -> dict[str, Any]:
    return {"place": spec.place, "coordinator": address, "acquired_by": info.acquired or me,
            "acquired_at": datetime.now(UTC).isoformat(timespec="milliseconds")
            .replace("+00:00", "Z"), "reused": reused, "allowed": allowed,
            "exporter": res.exporter, "resource": res.name, "url": res.url,
            "serial": (res.params.get("extra") or {}).get("path"),
            "power": list(info.power), "place_changed": info.changed,
            "labgrid_version": labgrid_version()}


def acquire_place(spec: LabgridPort, *, reuse: bool = False, token: str | None = None,
                  stop: threading.Event | None = None) -> dict[str, Any]:
    """Acquire *spec*'s place for :func:`identity` and wait for its serial port.

    With *reuse*, a place already acquired by this identity is taken as it is (``--resume``
    after a crash); a place whose holder allowed this identity is used without acquiring it
    (``allowed: true``, never released by benchctl). *token*: the reservation the place is
    allocated to for us (``$LG_TOKEN`` or benchctl's own). Raises BenchLocked (exit 3) naming
    the holder when it is acquired by, or reserved for, anybody else; BenchUnavailable (exit 3)
    when it does not exist, has no (available) serial port, or the coordinator cannot be
    reached; Interrupted (130) when *stop* is set meanwhile. Returns the provenance record:
    ``{place, coordinator, acquired_by, acquired_at, reused, allowed, exporter, resource, url,
    serial, power, place_changed, labgrid_version}`` (``place_changed``: the coordinator's
    last-change stamp of the place once held, epoch s of the coordinator's clock).
    """
    address = coordinator_address(spec.coordinator)
    me = identity()
    client = client_module()

    async def op(session: Any) -> dict[str, Any]:
        info = await snapshot(session, spec.place, address)
        allowed = info.acquired not in (None, me) and info.usable_by(me)
        reused = info.acquired == me and reuse
        if info.acquired and not (reused or allowed):
            raise BenchLocked(held_message(spec, address, info, me))
        if not info.acquired and info.reserved_for_other(me, token):
            raise BenchLocked(held_message(spec, address, info, me))
        if not (reused or allowed):
            _, res = pick_serial(info, spec, address)
            if res is None or not res.avail:
                raise BenchUnavailable(f"labgrid place '{spec.place}' on {address}: its serial "
                                       "port is not available (exporter offline?)")
            try:
                await command(session, "acquire", place=spec.place, allow_unmatched=False)
            except client.Error as exc:  # acquired meanwhile, resource busy, not reserved …
                info = await snapshot(session, spec.place, address)
                if (info.acquired and info.acquired != me) or info.reserved_for_other(me, token):
                    raise BenchLocked(held_message(spec, address, info, me)) from None
                raise BenchUnavailable(f"labgrid place '{spec.place}' on {address} cannot be "
                                       f"acquired: {detail(exc)}") from None
        try:
            res = await _wait_serial(session, spec, address, spec.timeout_s)
        except BenchUnavailable:
            if not (reused or allowed):
                with contextlib.suppress(Exception):
                    await command(session, "release_from", place=spec.place, acquired=me)
            raise
        info = await snapshot(session, spec.place, address)
        return _record(spec, address, me, res, info, reused=reused, allowed=allowed)

    return with_session(address, op, spec.timeout_s + 5.0, stop)


async def _wait_serial(session: Any, spec: LabgridPort, address: str,
                       wait_s: float) -> SerialResource:
    """The acquired place's serial resource once its exporter publishes the port (≤ wait_s)."""
    me = identity()
    deadline = time.monotonic() + wait_s
    while True:
        place = get_place(session, spec.place, address)
        info = place_info(place, resources_of(session))
        if not info.usable_by(me):
            state = (f"acquired by {place.acquired}, not by you ({me})" if place.acquired
                     else "not acquired")
            raise BenchUnavailable(f"labgrid place '{spec.place}' on {address} is {state}; "
                                   "it must be acquired by you first (benchctl run does that; "
                                   f"by hand: labgrid-client -x {address} -p {spec.place} "
                                   "acquire)")
        _, res = pick_serial(info, spec, address)
        if res is None:  # its exporter is gone (waiting would not bring it back soon)
            raise BenchUnavailable(f"labgrid place '{spec.place}' on {address}: its serial "
                                   "port has no exporter (the exporter is offline)")
        if res.avail and res.acquired == spec.place and res.url:
            if res.params.get("extra", {}).get("proxy_required"):
                raise BenchUnavailable(f"labgrid place '{spec.place}': {res.name} is only "
                                       "reachable through an SSH proxy (not supported)")
            return res
        if time.monotonic() >= deadline:
            why = ("the resource is not available" if not res.avail else
                   "the exporter has not started ser2net for it")
            raise BenchUnavailable(f"labgrid place '{spec.place}' on {address}: no serial port "
                                   f"to open ({why}, waited {wait_s:g} s)")
        await asyncio.sleep(POLL_S)


def serial_url(spec: LabgridPort) -> str:
    """``rfc2217://host:port`` of the place's serial port now (asked anew at every open, so a
    restarted exporter is found again); the place must be usable by :func:`identity`."""
    address = coordinator_address(spec.coordinator)

    async def op(session: Any) -> SerialResource:
        return await _wait_serial(session, spec, address, spec.timeout_s)

    res = with_session(address, op, spec.timeout_s + 5.0)
    assert res.url is not None
    return res.url


def release_place(spec: LabgridPort, timeout_s: float | None = None) -> bool:
    """Release the place if :func:`identity` holds it (labgrid's ``release-from``: never
    somebody else's); True if it was held and released. *timeout_s*: the coordinator's
    reply timeout (default the spec's + 5 s)."""
    address = coordinator_address(spec.coordinator)
    me = identity()

    async def op(session: Any) -> bool:
        if get_place(session, spec.place, address).acquired != me:
            return False
        await command(session, "release_from", place=spec.place, acquired=me)
        return True

    return with_session(address, op, timeout_s or spec.timeout_s + 5.0)


def poll_reservation(spec: LabgridPort, token: str, stop: threading.Event | None) -> Reserved:
    """Reservation *token* now (labgrid's PollReservation request, which also keeps it
    alive; the client offers it only as ``_wait_reservation``, a loop without a bound);
    BenchUnavailable (exit 3) for a token the coordinator does not know."""
    client_module()
    from labgrid.remote.generated import labgrid_coordinator_pb2 as pb

    address = coordinator_address(spec.coordinator)

    async def op(session: Any) -> Reserved:
        try:
            reply = await session.stub.PollReservation(pb.PollReservationRequest(token=token))
        except Exception as exc:  # grpc: unknown token
            raise BenchUnavailable(f"labgrid reservation {token} on {address}: "
                                   f"{detail(exc)}") from None
        return reservation_of(reply.reservation)

    return with_session(address, op, spec.timeout_s, stop)


def create_reservation(spec: LabgridPort, stop: threading.Event | None) -> str:
    """A new reservation for *spec*'s place (filter ``name=<place>``, priority 0), made with
    labgrid's ``reserve --shell`` command; its token."""
    address = coordinator_address(spec.coordinator)

    async def op(session: Any) -> str:
        lines = await command(session, "create_reservation", filters=[f"name={spec.place}"],
                              prio=0.0, shell=True, wait=False)
        for line in lines:
            if line.startswith("export LG_TOKEN="):
                return line.split("=", 1)[1].strip()
        raise BenchUnavailable(f"labgrid coordinator {address}: no reservation token in the "
                               f"reply to reserve name={spec.place} ({'; '.join(lines)})")

    return with_session(address, op, spec.timeout_s, stop)


def cancel_reservation(spec: LabgridPort, token: str) -> None:
    """Cancel reservation *token* (labgrid's ``cancel-reservation``)."""
    address = coordinator_address(spec.coordinator)

    async def op(session: Any) -> None:
        await command(session, "cancel_reservation", token=token)

    with_session(address, op, spec.timeout_s)


def busy_place(spec: LabgridPort, stop: threading.Event | None) -> PlaceInfo | None:
    """The place if somebody else holds or reserved it now, else None."""
    address = coordinator_address(spec.coordinator)
    me = identity()

    async def op(session: Any) -> PlaceInfo:
        return await snapshot(session, spec.place, address)

    info = with_session(address, op, spec.timeout_s, stop)
    other = info.acquired not in (None, me) and not info.usable_by(me)
    return info if other or (not info.acquired and info.reserved_for_other(me, None)) else None
