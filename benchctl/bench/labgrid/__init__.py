"""Benches in a labgrid lab (docs/automation.md "Benches in a labgrid lab").

One module a job: :mod:`.client` (sessions with the coordinator on a private event-loop
thread, labgrid's client commands, :func:`identity`, :func:`shutdown`), :mod:`.lab`
(snapshots: resources, places, reservations; :func:`lab_listing`), :mod:`.places` (acquire,
resolve the serial port, release: one request each), :mod:`.reserve` (waiting through a
reservation), :mod:`.watch` (a held place during a campaign: outages, kicks, power cycles),
:mod:`.hold` (holding the places over a command). Nothing here imports labgrid itself until
the coordinator is asked (it is an optional extra).
"""

from __future__ import annotations

from benchctl.bench.labgrid.client import identity, shutdown
from benchctl.bench.labgrid.lab import lab_listing

__all__ = ["identity", "lab_listing", "shutdown"]
