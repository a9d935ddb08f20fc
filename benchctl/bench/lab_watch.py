"""Holding labgrid places over a command: reservations before it, outages and kicks during
it, power-cycling a wedged board, and the release after it.

:func:`hold_places` acquires the place of every labgrid bench (all or nothing, in place-name
order) before anything starts and releases them when the command ends, however it ends
(success, failure, an exception, SIGINT/SIGTERM/SIGHUP: the handlers set a flag or raise in
the main thread, so the release runs as the stack unwinds); :func:`hold_bench` is the same
with the bench lock for the one-shot commands (``probe``, ``calibrate``). A ``kill -9``
leaves the places acquired: ``--resume`` of that run directory takes them over (the journal's
``campaign_start`` names them), anything else exits 3 naming the holder.

Before: :func:`reserve` takes a place through a labgrid reservation. With ``$LG_TOKEN``
(``labgrid-client reserve --wait --shell name=bench-3 …`` or any tag filter), that reservation
is polled (which keeps it alive: labgrid expires a reservation nobody polls for 60 s) until it
is allocated, at most *wait_s* s; it must be allocated to the bench's place. Without a token
and with *wait_s* > 0, a place acquired by or reserved for somebody else gets benchctl's own
reservation (filter ``name=<place>``: labgrid's scheduler queues it by priority and age) and
is waited for the same way; it is cancelled when the place is released. Every wait polls once
a second, says so once a minute (*note*), and ends within 0.05 s of the stop event.

During: :class:`PlaceWatch` is asked after every failed attempt of a labgrid bench whether the
lab caused it. The coordinator unreachable or silent is an **outage**: no attempt is counted,
the watch retries with the campaign's backoff (``--backoff``, ``--backoff-max``) and reports
every pause (``lab_away``) until the coordinator answers, the place's serial port is back and
the place is held again (a restarted coordinator forgets acquisitions: the place is acquired
anew, ``lab_back``), at most ``outage_max_s`` (then :class:`BenchLost`). A place that was
released while the coordinator stayed up (``labgrid-client release --kick``), or that is now
acquired by or reserved for somebody else, is :class:`BenchLost` at once: the campaign stops
that bench cleanly and resumably instead of retrying. :meth:`PlaceWatch.power_cycle` switches
the place off and on through labgrid's power driver when the place has a power resource.
"""

from __future__ import annotations

import contextlib
import functools
import os
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

from benchctl.bench.config import BenchConfig, LabgridPort, coordinator_address
from benchctl.bench.labgrid import (
    CoordinatorAway,
    PlaceInfo,
    Reserved,
    command,
    identity,
    with_session,
)
from benchctl.bench.locking import lock_all
from benchctl.bench.places import (
    INTERRUPTED_RELEASE_S,
    acquire_place,
    busy_place,
    cancel_reservation,
    create_reservation,
    held_message,
    pick_serial,
    poll_reservation,
    release_place,
    snapshot,
)
from benchctl.errors import BenchLocked, BenchUnavailable, Interrupted, UserError

#: Poll interval of a reservation (labgrid-client's own ``reserve --wait`` polls every 1 s), s.
RESERVATION_POLL_S = 1.0
#: How often a wait for a reservation says that it is still waiting, s.
WAIT_NOTE_S = 60.0
#: Off time of a power cycle, s.
POWER_OFF_S = 1.0
#: Tolerance when comparing the coordinator's change stamps of a place (its own clock), s.
CHANGED_SLACK_S = 1e-3


class BenchLost(BenchUnavailable):
    """The bench's place went to somebody else, or its lab stayed away too long: the campaign
    stops using the bench (its runs stay pending; exit 3; ``--resume`` continues)."""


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


class PlaceWatch:
    """The lab behind one labgrid bench of a running campaign (see the module docstring).

    *delay_s(k)*: the pause before the k-th look at an away coordinator, s; *report(event,
    message, fields)*: journals the event and shows the message; *record*: the bench's
    provenance record (its ``reservation`` and ``power`` are used)."""

    def __init__(self, bench: str, spec: LabgridPort, record: dict[str, Any], *,
                 delay_s: Callable[[int], float], outage_max_s: float,
                 stop: threading.Event,
                 report: Callable[[str, str, dict[str, Any]], None]) -> None:
        self.bench, self.spec, self.record = bench, spec, record
        self.address = coordinator_address(spec.coordinator)
        self.delay_s, self.outage_max_s = delay_s, outage_max_s
        self.stop, self.report = stop, report

    def _look(self) -> PlaceInfo:
        async def op(session: Any) -> PlaceInfo:
            return await snapshot(session, self.spec.place, self.address)

        return with_session(self.address, op, self.spec.timeout_s, self.stop)

    def _lost(self, info: PlaceInfo) -> BenchLost:
        where = f"labgrid place '{self.spec.place}' on {self.address}"
        if info.acquired is None and info.reservation is None:
            why = "was released by somebody else while benchctl held it (release --kick)"
        else:
            why = "was taken away: " + held_message(self.spec, self.address, info,
                                                   identity()).split(" is ", 1)[1]
        return BenchLost(f"bench '{self.bench}': {where} {why}")

    def _serial_ready(self, info: PlaceInfo) -> bool:
        try:
            _, res = pick_serial(info, self.spec, self.address)
        except BenchUnavailable:
            return False
        return res is not None and res.avail

    def forgotten(self, info: PlaceInfo) -> bool:
        """Whether a free place was forgotten by a restarted coordinator rather than
        released: nothing changed it since benchctl held it (labgrid stamps every release
        with the time; a restart reloads the stamp saved in places.yaml, or an older one)."""
        held = self.record.get("place_changed")
        return (info.acquired is None and not self.record.get("allowed")
                and isinstance(held, int | float) and info.changed <= held + CHANGED_SLACK_S)

    def after_failure(self) -> bool:
        """After a failed attempt: True when the lab was away and is back (place held again:
        retry without counting the attempt), False when the failure was the bench's own (or
        a stop arrived). Raises BenchLost (place gone to somebody else, or away longer than
        ``outage_max_s``)."""
        me = identity()
        token = self.record.get("reservation")
        away_since: float | None = None
        k = 0
        while not self.stop.is_set():
            why = ""
            try:
                info = self._look()
                if info.usable_by(me):
                    if away_since is None:
                        return False  # the coordinator never went away: the bench's own
                    if self._serial_ready(info):
                        self._back(away_since, reacquired=False)
                        return True
                    why = "the place's serial port is not back yet"
                elif info.acquired is not None or info.reserved_for_other(me, token):
                    raise self._lost(info)  # somebody else's now
                elif away_since is None and not self.forgotten(info):
                    raise self._lost(info)  # released by somebody else (release --kick)
                else:  # a restarted coordinator forgot the acquisition: acquire it again
                    rec = acquire_place(self.spec, token=token, stop=self.stop)
                    self.record["place_changed"] = rec["place_changed"]
                    self._back(away_since, reacquired=True, url=rec["url"])
                    return True
            except Interrupted:
                return False
            except BenchLocked as exc:  # acquired by somebody else in between
                raise BenchLost(f"bench '{self.bench}': {exc}") from None
            except CoordinatorAway as exc:
                why = str(exc)
            except BenchLost:
                raise
            except BenchUnavailable as exc:  # place or exporter not back after a restart:
                why = str(exc)  # the lab is not whole yet, wait for it like an outage
            now = time.monotonic()
            away_since = now if away_since is None else away_since
            away = now - away_since
            if away >= self.outage_max_s:
                raise BenchLost(f"bench '{self.bench}': the labgrid lab at {self.address} has "
                                f"been away for {away:.0f} s (--outage-max "
                                f"{self.outage_max_s:g} s): {why}")
            k += 1
            delay = max(0.0, min(self.delay_s(k), self.outage_max_s - away))
            self.report("lab_away", f"bench '{self.bench}': {why}; no attempt is counted, "
                        f"looking again in {delay:.1f} s (away {away:.0f} s of at most "
                        f"{self.outage_max_s:g} s)",
                        {"reason": why, "retry_in_s": delay, "away_s": away})
            self.stop.wait(delay)
        return False

    def _back(self, away_since: float | None, *, reacquired: bool, url: str | None = None
              ) -> None:
        away = 0.0 if away_since is None else time.monotonic() - away_since
        what = (f"acquired place '{self.spec.place}' again (serial {url})" if reacquired
                else f"place '{self.spec.place}' still held")
        self.report("lab_back", f"bench '{self.bench}': labgrid coordinator {self.address} "
                    f"is back; {what}", {"away_s": away, "reacquired": reacquired,
                                         **({"url": url} if url else {})})

    def power_cycle(self) -> bool:
        """Switch the place's power off and on (labgrid's ``power cycle``) when it has a power
        resource; True if it was cycled. Reported either way when it has one."""
        names = self.record.get("power") or []
        if not names:
            return False

        async def op(session: Any) -> None:
            await command(session, "power", place=self.spec.place, action="cycle",
                          delay=POWER_OFF_S, name=None)

        try:
            with_session(self.address, op, self.spec.timeout_s + POWER_OFF_S)
        except BenchUnavailable as exc:
            self.report("power_cycle", f"bench '{self.bench}': power cycle through "
                        f"{names[0]} failed: {exc}", {"resource": names[0], "ok": False,
                                                      "reason": str(exc)})
            return False
        self.report("power_cycle", f"bench '{self.bench}': power-cycled labgrid place "
                    f"'{self.spec.place}' through {names[0]} (off {POWER_OFF_S:g} s)",
                    {"resource": names[0], "ok": True})
        return True


def watches_for(benches: Sequence[BenchConfig], records: dict[str, dict[str, Any]], *,
                delay_s: Callable[[int], float], outage_max_s: float, stop: threading.Event,
                report: Callable[[str, str, str, dict[str, Any]], None]
                ) -> dict[str, PlaceWatch]:
    """A :class:`PlaceWatch` for every bench with a held place (*records*: bench name ->
    provenance record, from :func:`benchctl.bench.places.hold_places`); *report(bench,
    event, message, fields)*."""
    out = {}
    for b in benches:
        if b.name in records and b.port.labgrid is not None:
            out[b.name] = PlaceWatch(b.name, b.port.labgrid, records[b.name], delay_s=delay_s,
                                     outage_max_s=outage_max_s, stop=stop,
                                     report=functools.partial(report, b.name))
    return out


def place_key(bench: BenchConfig) -> tuple[str, str]:
    lg = bench.port.labgrid
    assert lg is not None
    return coordinator_address(lg.coordinator), lg.place


def reusable(bench: BenchConfig, previous: Mapping[str, Any] | None) -> bool:
    """Whether the previous invocation on this run directory held this bench's place as
    this identity (its journal's ``campaign_start`` ``labgrid`` record)."""
    rec = (previous or {}).get(bench.name)
    if not isinstance(rec, Mapping):
        return False
    address, place = place_key(bench)
    return (rec.get("place"), rec.get("coordinator"), rec.get("acquired_by")) == (
        place, address, identity())


@contextlib.contextmanager
def hold_places(
    benches: Sequence[BenchConfig],
    *,
    previous: Mapping[str, Any] | None = None,
    on_note: Callable[[str], None] | None = None,
    on_release_problem: Callable[[str], None] | None = None,
    stop: threading.Event | None = None,
    wait_s: float = 0.0,
) -> Iterator[dict[str, dict[str, Any]]]:
    """Acquire the place of every labgrid bench; yields ``{bench name: provenance record}``
    (empty, without importing labgrid, when no bench is a labgrid place).

    *previous*: the ``labgrid`` records of the run directory being resumed; a place still
    acquired by this identity for it is reused (``reused: true``, a note says so). A place that
    is busy raises BenchLocked (exit 3) after the places taken so far are released again,
    unless *wait_s* > 0 or ``$LG_TOKEN`` is set: then it is waited for through a reservation
    (:func:`benchctl.bench.lab_watch.reserve`, at most *wait_s* s, interruptible by *stop*).
    Every place acquired here is released on the way out (and benchctl's own reservation
    cancelled); a release that fails is reported through *on_release_problem* (default
    *on_note*) with the command that releases it by hand.
    """
    lab = sorted((b for b in benches if b.port.labgrid is not None), key=place_key)
    held: dict[str, dict[str, Any]] = {}
    specs: dict[str, LabgridPort] = {}
    own_tokens: dict[str, LabgridPort] = {}
    try:
        env = env_reservation([b.port.labgrid for b in lab if b.port.labgrid is not None],
                              wait_s=wait_s, stop=stop, note=on_note)
        for b in lab:
            spec = b.port.labgrid
            assert spec is not None
            try:
                if env is not None and env[1] == place_key(b):
                    token: str | None = env[0]
                else:
                    token = reserve(spec, wait_s=wait_s, stop=stop, note=on_note)
                    if token is not None:
                        own_tokens[token] = spec
                try:
                    rec = acquire_place(spec, reuse=reusable(b, previous), token=token,
                                        stop=stop)
                except Interrupted:  # the acquisition may have gone through: undo it (briefly)
                    with contextlib.suppress(UserError):
                        release_place(spec, timeout_s=INTERRUPTED_RELEASE_S)
                    raise
            except UserError as exc:
                raise type(exc)(f"bench '{b.name}': {exc}") from None
            rec["reservation"] = token
            held[b.name] = rec
            if not rec["allowed"]:
                specs[b.name] = spec
            if on_note is not None and rec["reused"]:
                on_note(f"bench '{b.name}': reusing labgrid place '{rec['place']}' on "
                        f"{rec['coordinator']}, still acquired by {rec['acquired_by']} for "
                        "this run directory (the previous benchctl did not release it)")
            if on_note is not None and rec["allowed"]:
                on_note(f"bench '{b.name}': labgrid place '{rec['place']}' is acquired by "
                        f"{rec['acquired_by']}, who allowed you ({identity()}); using it "
                        "without acquiring (it stays theirs)")
        yield held
    finally:
        report = on_release_problem or on_note
        for name in reversed(list(specs)):
            spec = specs[name]
            try:
                release_place(spec)
            except UserError as exc:
                if report is not None:
                    addr = coordinator_address(spec.coordinator)
                    report(f"bench '{name}': could not release labgrid place '{spec.place}' "
                           f"({exc}); release it with: labgrid-client -x {addr} -p "
                           f"{spec.place} release")
        for token, spec in own_tokens.items():
            with contextlib.suppress(UserError):
                cancel_reservation(spec, token)


@contextlib.contextmanager
def hold_bench(bench: BenchConfig, *, lock: bool, on_note: Callable[[str], None] | None,
               stop: threading.Event | None = None) -> Iterator[dict[str, Any] | None]:
    """For a one-shot command (``probe``, ``calibrate``): the bench lock (*lock*) and, for a
    labgrid bench, its place, as ``benchctl run`` takes them; yields the place's provenance
    record (None for other benches). Released on the way out, also after a signal."""
    with contextlib.ExitStack() as stack:
        if lock:
            stack.enter_context(lock_all([(bench.resolved_url(), bench.name)],
                                         on_stale=on_note))
        held = stack.enter_context(hold_places([bench], on_note=on_note, stop=stop))
        yield held.get(bench.name)
