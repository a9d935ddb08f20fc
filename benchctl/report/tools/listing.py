"""What is in an output root (``benchctl ls``): campaigns, their run directories, run counts.

Read-only. Per run directory the run counts come from ``summary.json`` (written when
``benchctl run`` ends), else from the journal (a campaign still running or killed), else from
the run files alone; ``report`` names report.html when it exists.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from benchctl.acquire import outdir
from benchctl.acquire.journal import journal_state, read_journal
from benchctl.errors import ConfigError

STATUSES = ("complete", "failed", "aborted", "pending")


@dataclass
class RunDirInfo:
    """One ``<campaign>/<stamp>`` directory."""

    campaign: str
    stamp: str
    path: str
    status: str  # complete | failed | interrupted | running/unfinished | unknown
    counts: dict[str, int]
    source: str  # summary.json | journal | run files
    latest: bool = False
    report: str | None = None


@dataclass
class CampaignListing:
    """A campaign folder and its run directories, newest first."""

    name: str
    path: str
    run_dirs: list[RunDirInfo] = field(default_factory=list)


def _from_summary(path: Path) -> tuple[str, dict[str, int]] | None:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    counts = doc.get("counts") if isinstance(doc, dict) else None
    if not isinstance(counts, dict):
        return None
    return str(doc.get("status", "unknown")), {k: int(counts.get(k, 0) or 0) for k in STATUSES}


def _from_journal(path: Path) -> tuple[str, dict[str, int]] | None:
    events = read_journal(path)
    if not events:
        return None
    state = journal_state(events)
    failed = sum(1 for e in state.failed.values() if e.get("event") == "run_failed")
    aborted = len(state.failed) - failed
    planned = state.start.get("runs") if state.start else None
    total = int(planned) if isinstance(planned, int) else len(state.complete) + len(state.failed)
    counts = {"complete": len(state.complete), "failed": failed, "aborted": aborted}
    counts["pending"] = max(total - sum(counts.values()), 0)
    return ("ended" if state.ended else "unfinished"), counts


def _from_files(run_dir: Path) -> tuple[str, dict[str, int]]:
    counts = dict.fromkeys(STATUSES, 0)
    runs = run_dir / outdir.RUNS
    names = [p.name for p in runs.glob("*.h5")] if runs.is_dir() else []
    complete = {n[:-3] for n in names if ".attempt" not in n}
    counts["complete"] = len(complete)
    others = {n.split(".attempt")[0]: n for n in sorted(names) if ".attempt" in n}
    for key, n in others.items():
        if key not in complete:
            counts["aborted" if n.endswith(".aborted.h5") else "failed"] += 1
    return "unknown", counts


def run_dir_info(campaign: str, run_dir: Path, latest: Path | None) -> RunDirInfo:
    """Counts and report of one run directory."""
    source = "summary.json"
    got = _from_summary(run_dir / outdir.SUMMARY)
    if got is None:
        source, got = "journal", _from_journal(run_dir / outdir.JOURNAL)
    if got is None:
        source, got = "run files", _from_files(run_dir)
    status, counts = got
    page = run_dir / "report.html"
    return RunDirInfo(campaign=campaign, stamp=run_dir.name, path=str(run_dir), status=status,
                      counts=counts, source=source,
                      latest=latest is not None and run_dir.resolve() == latest.resolve(),
                      report=str(page) if page.is_file() else None)


def list_results(root: Path) -> list[CampaignListing]:
    """Every campaign folder under ``root`` with its stamp directories (newest first);
    ConfigError when ``root`` is not a directory."""
    root = Path(root)
    if not root.is_dir():
        raise ConfigError(f"{root}: results directory not found")
    out = []
    for c in sorted(p for p in root.iterdir() if p.is_dir() and not p.is_symlink()):
        stamps = outdir.stamp_dirs(c)
        if not stamps:
            continue
        link = c / outdir.LATEST
        latest = link.resolve() if link.is_symlink() else None
        listing = CampaignListing(name=c.name, path=str(c))
        listing.run_dirs = [run_dir_info(c.name, d, latest) for d in reversed(stamps)]
        out.append(listing)
    out.sort(key=lambda c: c.run_dirs[0].stamp, reverse=True)
    return out


def listing_json(campaigns: list[CampaignListing]) -> dict[str, Any]:
    """The ``--json`` document."""
    return {"campaigns": [asdict(c) for c in campaigns]}
