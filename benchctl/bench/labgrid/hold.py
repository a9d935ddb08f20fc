"""Holding labgrid places over a command, and releasing them however it ends.

:func:`hold_places` acquires the place of every labgrid bench (all or nothing, in place-name
order; through a reservation when one is needed: :mod:`benchctl.bench.labgrid.reserve`)
before anything starts and releases them when the command ends, however it ends (success,
failure, an exception, SIGINT/SIGTERM/SIGHUP: the handlers set a flag or raise in the main
thread, so the release runs as the stack unwinds); :func:`hold_bench` is the same with the
bench lock for the one-shot commands (``probe``, ``calibrate``). A ``kill -9`` leaves the
places acquired: ``--resume`` of that run directory takes them over (the journal's
``campaign_start`` names them), anything else exits 3 naming the holder.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

from benchctl.bench.config import BenchConfig, LabgridPort, coordinator_address
from benchctl.bench.labgrid.client import identity
from benchctl.bench.labgrid.places import (
    INTERRUPTED_RELEASE_S,
    acquire_place,
    cancel_reservation,
    release_place,
)
from benchctl.bench.labgrid.reserve import env_reservation, reserve
from benchctl.bench.locking import lock_all
from benchctl.errors import Interrupted, UserError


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
    (:func:`benchctl.bench.labgrid.reserve.reserve`, at most *wait_s* s, interruptible by *stop*).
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
                except Interrupted:  # the acquisition may have gone through: undo it (bounded)
                    try:
                        release_place(spec, timeout_s=INTERRUPTED_RELEASE_S)
                    except UserError as exc:
                        report = on_release_problem or on_note
                        if report is not None:
                            report(_release_by_hand(b.name, spec, exc))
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
                    report(_release_by_hand(name, spec, exc))
        for token, spec in own_tokens.items():
            with contextlib.suppress(UserError):
                cancel_reservation(spec, token)


def _release_by_hand(name: str, spec: LabgridPort, exc: Exception) -> str:
    """The note for a place benchctl could not release: why, and the command that does."""
    addr = coordinator_address(spec.coordinator)
    return (f"bench '{name}': could not release labgrid place '{spec.place}' ({exc}); release "
            f"it with: labgrid-client -x {addr} -p {spec.place} release")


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
