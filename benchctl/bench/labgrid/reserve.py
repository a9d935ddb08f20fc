"""Waiting for a labgrid place through a reservation, before a command acquires it.

With ``$LG_TOKEN`` (``labgrid-client reserve --wait --shell name=bench-3`` or any tag filter,
``board=adxl346``), :func:`env_reservation` polls that reservation (which keeps it alive:
labgrid expires a reservation nobody polls for 60 s) until it is allocated, at most *wait_s*
s; the place it is allocated to must be one of the command's benches' places, which is then
acquired through it (the others as usual). Without a token and with *wait_s* > 0,
:func:`reserve` gives a place acquired by or reserved for somebody else benchctl's own
reservation (filter ``name=<place>``: labgrid's scheduler queues it by priority and age),
waited for the same way and cancelled when the place is released. Every wait polls once a
second, says so once a minute (*note*), and ends within 0.05 s of the stop event.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections.abc import Callable, Sequence

from benchctl.bench.config import LabgridPort, coordinator_address
from benchctl.bench.labgrid.client import identity
from benchctl.bench.labgrid.lab import Reserved
from benchctl.bench.labgrid.places import (
    busy_place,
    cancel_reservation,
    create_reservation,
    held_message,
    poll_reservation,
)
from benchctl.errors import BenchLocked, BenchUnavailable, Interrupted

#: Poll interval of a reservation (labgrid-client's own ``reserve --wait`` polls every 1 s), s.
RESERVATION_POLL_S = 1.0
#: How often a wait for a reservation says that it is still waiting, s.
WAIT_NOTE_S = 60.0


def wait_allocated(spec: LabgridPort, token: str, *, wait_s: float,
                   stop: threading.Event | None, note: Callable[[str], None] | None
                   ) -> Reserved:
    """Poll reservation *token* on *spec*'s coordinator (every RESERVATION_POLL_S s, which
    keeps it alive) until it is allocated, at most *wait_s* s. Raises BenchLocked (exit 3)
    when it is still waiting then, BenchUnavailable when it is unknown, expired or invalid,
    Interrupted (130) on *stop*."""
    address = coordinator_address(spec.coordinator)
    deadline = time.monotonic() + wait_s
    said = time.monotonic()
    while True:
        res = poll_reservation(spec, token, stop)
        if res.state in ("allocated", "acquired"):
            return res
        if res.state != "waiting":
            raise BenchUnavailable(f"labgrid reservation {token} on {address} is "
                                   f"{res.state} (make a new one: labgrid-client reserve)")
        left = deadline - time.monotonic()
        if left <= 0:
            raise BenchLocked(f"labgrid reservation {token} on {address} is still waiting "
                              f"after {wait_s:g} s (filter {res.filters}; --wait S waits "
                              "longer)")
        if note is not None and time.monotonic() - said >= WAIT_NOTE_S:
            said = time.monotonic()
            note(f"still waiting for labgrid reservation {token} (filter {res.filters}, "
                 f"{wait_s - left:.0f} s of at most {wait_s:g} s)")
        if stop is not None and stop.wait(min(RESERVATION_POLL_S, left)):
            raise Interrupted(f"interrupted while waiting for labgrid reservation {token}")
        if stop is None:
            time.sleep(min(RESERVATION_POLL_S, left))


def env_reservation(specs: Sequence[LabgridPort], *, wait_s: float,
                    stop: threading.Event | None, note: Callable[[str], None] | None
                    ) -> tuple[str, tuple[str, str]] | None:
    """``$LG_TOKEN`` (``labgrid-client reserve --wait --shell`` with any filter: a place
    name or tags) as ``(token, (coordinator, place))`` once it is allocated (waited for like
    :func:`wait_allocated`, on the first bench's coordinator); None without it. The place
    it is allocated to must be one of *specs*' (BenchUnavailable, exit 3, naming both)."""
    token = os.environ.get("LG_TOKEN") or None
    if token is None or not specs:
        return None
    res = wait_allocated(specs[0], token, wait_s=wait_s, stop=stop, note=note)
    address = coordinator_address(specs[0].coordinator)
    ours = sorted({s.place for s in specs if coordinator_address(s.coordinator) == address})
    if res.place not in ours:
        raise BenchUnavailable(f"labgrid reservation {token} ($LG_TOKEN, filter "
                               f"{res.filters}) is allocated to place '{res.place}' on "
                               f"{address}, which is not the place of a bench here "
                               f"({', '.join(ours)}): name that place in the bench config, "
                               "or reserve the bench's place (name=PLACE)")
    return token, (address, str(res.place))


def reserve(spec: LabgridPort, *, wait_s: float, stop: threading.Event | None,
            note: Callable[[str], None] | None) -> str | None:
    """The token of benchctl's own reservation for a place acquired by, or reserved for,
    somebody else, once it is allocated (*wait_s* > 0; filter ``name=<place>``); None when
    the place is not busy or *wait_s* is 0. The reservation is cancelled again when the wait
    fails (BenchLocked, exit 3, when it ends first; Interrupted on *stop*)."""
    address = coordinator_address(spec.coordinator)
    busy = busy_place(spec, stop) if wait_s > 0 else None
    if busy is None:
        return None
    token = create_reservation(spec, stop)
    if note is not None:
        note(f"labgrid place '{spec.place}' on {address} is busy ("
             f"{held_message(spec, address, busy, identity()).split(' is ', 1)[1][:80]}…); "
             f"waiting for it through reservation {token} (at most {wait_s:g} s)")
    try:
        wait_allocated(spec, token, wait_s=wait_s, stop=stop, note=note)
    except BaseException:
        with contextlib.suppress(BenchUnavailable, Interrupted):
            cancel_reservation(spec, token)
        raise
    return token
