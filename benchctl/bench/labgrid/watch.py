"""A labgrid bench's lab during a campaign: outages, kicks and power cycles.

:class:`PlaceWatch` is asked after every failed attempt of a labgrid bench whether the lab
caused it. The coordinator unreachable or silent is an **outage**: no attempt is counted, the
watch looks again with the campaign's backoff (``--backoff``, ``--backoff-max``) and reports
every pause (``lab_away``) until the coordinator answers, the place's serial port is back and
the place is held again (a restarted coordinator forgets acquisitions: the place is acquired
anew, ``lab_back``), at most ``outage_max_s`` (then :class:`BenchLost`). A free place that
nothing changed since benchctl held it (the coordinator's change stamp, ``place_changed``)
was forgotten by a quick restart, not released: it is acquired again too. A place released
by somebody else (``labgrid-client release --kick``: the release stamps the place), or now
acquired by or reserved for somebody else, is :class:`BenchLost` at once: the campaign stops
that bench cleanly and resumably instead of retrying. :meth:`PlaceWatch.power_cycle`
switches the place off and on through labgrid's power driver when the place has a power
resource.
"""

from __future__ import annotations

import functools
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from benchctl.bench.config import BenchConfig, LabgridPort, coordinator_address
from benchctl.bench.labgrid.client import CoordinatorAway, command, identity, with_session
from benchctl.bench.labgrid.lab import PlaceInfo
from benchctl.bench.labgrid.places import acquire_place, held_message, pick_serial, snapshot
from benchctl.errors import BenchLocked, BenchUnavailable, Interrupted

#: Off time of a power cycle, s.
POWER_OFF_S = 1.0
#: Tolerance when comparing the coordinator's change stamps of a place (its own clock), s.
CHANGED_SLACK_S = 1e-3


class BenchLost(BenchUnavailable):
    """The bench's place went to somebody else, or its lab stayed away too long: the campaign
    stops using the bench (its runs stay pending; exit 3; ``--resume`` continues)."""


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
    provenance record, from :func:`benchctl.bench.labgrid.hold.hold_places`); *report(bench,
    event, message, fields)*."""
    out = {}
    for b in benches:
        if b.name in records and b.port.labgrid is not None:
            out[b.name] = PlaceWatch(b.name, b.port.labgrid, records[b.name], delay_s=delay_s,
                                     outage_max_s=outage_max_s, stop=stop,
                                     report=functools.partial(report, b.name))
    return out
