"""Where a report's data came from, read from its run files (the renderers only show it).

Per report: the bench(es) (name, port URL, and whether the data come from hardware or from
software: the ``sim://`` simulator, the firmware's host software-in-the-loop build or QEMU),
the firmware's ``*IDN?`` identity, the capture's first start and last end (UTC), the campaign
file's SHA-256, the benchctl version (and git commit, when the capture ran from a checkout)
and host of the capture, the benchctl version, commit and host of the report, the
experiment's metadata, and where each analysis setting came from. A property that differs
between runs lists each value with its number of runs.
"""

from __future__ import annotations

import socket
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from datetime import datetime
from typing import Any

from benchctl.acquire.runfile import RunData
from benchctl.acquire.store import source_commit

#: bench kinds whose data do not come from the sensor hardware (the page shows a banner)
NOT_HARDWARE = ("simulated", "software in the loop", "emulated")


def bench_kind(url: str, board: str) -> str:
    """``simulated`` (a ``sim://`` URL: benchctl's bench simulator), ``software in the loop``
    (the firmware's host build, board ``host-…``), ``emulated`` (QEMU, board ``…-qemu``) or
    ``hardware``."""
    if url.lower().startswith("sim://"):
        return "simulated"
    if board.startswith("host-"):
        return "software in the loop"
    if board.endswith("-qemu"):
        return "emulated"
    return "hardware"


def _url(run: RunData) -> str:
    """The port URL as configured (a labgrid place as ``labgrid://<coordinator>/<place>``)."""
    bench = run.bench
    port = getattr(bench, "port", None)
    if port is not None and getattr(port, "labgrid", None) is not None:
        return bench.resolved_url()
    return str(getattr(port, "url", "") or "")


def firmware_text(identity: dict[str, Any]) -> str:
    """``<firmware> <version> (build <build>) on <board>, DEVID=0x..`` from the run file's
    ``*IDN?`` reply ("not recorded" without one)."""
    if not identity.get("firmware"):
        return "not recorded"
    devid = identity.get("devid")
    dev = f", DEVID=0x{devid:02X}" if isinstance(devid, int) else ""
    return (f"{identity['firmware']} {identity.get('version', '?')} (build "
            f"{identity.get('build', '?')}) on {identity.get('board', '?')}{dev}")


def _distinct(runs: Sequence[RunData], get: Callable[[RunData], Any]) -> list[dict[str, Any]]:
    """Each distinct value of ``get(run)`` with the number of runs that have it, in run order."""
    counts = Counter(get(r) for r in runs)
    return [{"value": v, "runs": n} for v, n in counts.items()]


def _when(text: Any) -> datetime | None:
    try:
        return datetime.fromisoformat(str(text)) if text else None
    except ValueError:
        return None


def _iso(times: Iterable[datetime | None], pick: Callable[..., datetime]) -> str | None:
    known = [t for t in times if t is not None]
    return pick(known).isoformat().replace("+00:00", "Z") if known else None


def _software(run: RunData) -> str:
    version = str(run.attrs.get("version_benchctl", "unknown"))
    commit = run.attrs.get("version_benchctl_commit")
    return f"benchctl {version}" + (f" (commit {commit})" if commit else "")


def settings_source(settings: dict[str, Any], campaign_keys: Iterable[str],
                    sets: Iterable[str], filters_added: bool) -> dict[str, str]:
    """Where each analysis setting's value came from: ``--set``, ``--filter`` (filters the
    command line added to the campaign's), ``campaign`` (its ``analysis:``) or ``default``."""
    given, from_file = set(sets), set(campaign_keys)
    out = {}
    for key in settings:
        out[key] = ("--set" if key in given else "--filter" if key == "filters" and filters_added
                    else "campaign" if key in from_file else "default")
    return out


def provenance(runs: Sequence[RunData], *, report_versions: dict[str, str],
               settings_from: dict[str, str]) -> dict[str, Any]:
    """The provenance block of a report over ``runs`` (the readable run files it covers);
    JSON-ready. ``settings_from``: :func:`settings_source` of the analysis settings."""
    kinds = _distinct(runs, lambda r: bench_kind(_url(r), str(r.identity.get("board", ""))))
    not_hw = sum(k["runs"] for k in kinds if k["value"] in NOT_HARDWARE)
    metadata: dict[str, list[dict[str, Any]]] = {}
    for key in dict.fromkeys(k for r in runs for k in r.metadata):
        metadata[key] = _distinct(runs, lambda r, key=key: r.metadata.get(key))
    commit = source_commit()
    return {
        "runs": len(runs),
        "kind": kinds[0]["value"] if len(kinds) == 1 else "mixed",
        "kinds": kinds,
        "not_hardware_runs": not_hw,  # runs whose data come from software (banner when > 0)
        "benches": _distinct(runs, lambda r: f"{r.bench.name} ({_url(r)})"),
        "firmware": _distinct(runs, lambda r: firmware_text(r.identity)),
        "capture_start_utc": _iso((_when(r.attrs.get("start_utc")) for r in runs), min),
        "capture_end_utc": _iso((_when(r.attrs.get("end_utc")) for r in runs), max),
        "campaign_file": _distinct(runs, lambda r: str(r.campaign.get("path") or "unknown")),
        "campaign_sha256": _distinct(runs, lambda r: str(r.campaign.get("sha256") or "unknown")),
        "capture_software": _distinct(runs, _software),
        "capture_host": _distinct(runs, lambda r: str(r.attrs.get("host") or "unknown")),
        "report_software": {"benchctl": report_versions.get("benchctl", "unknown"),
                            "commit": commit},
        "report_host": socket.gethostname(),
        "metadata": metadata,
        "analysis_settings_source": settings_from,
    }
