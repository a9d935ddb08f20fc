"""Snapshots of a labgrid lab: serial and power resources, places (who holds, allowed,
reserved, tags) and reservations, as read from a client session of
:mod:`benchctl.bench.labgrid.client`; :func:`lab_listing` for ``benchctl ports --labgrid``."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

from benchctl.bench.config import coordinator_address
from benchctl.bench.labgrid.client import with_session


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
