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
    #: every report of the run directory: the default one first, then each variant
    #: (``reports/<id>/``), with its options and run selection (:func:`reports_of`)
    reports: list[dict[str, Any]] = field(default_factory=list)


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
                      report=str(page) if page.is_file() else None, reports=reports_of(run_dir))


def _report_entry(folder: Path) -> dict[str, Any] | None:
    """``{path, variant, options, runs, of, generated_utc}`` of the report.html in
    ``folder`` (None without one); ``options`` is "" for the campaign's default report,
    None when its report.json is missing or unreadable."""
    page = folder / "report.html"
    if not page.is_file():
        return None
    entry: dict[str, Any] = {"path": str(page), "variant": None, "options": None,
                             "runs": None, "of": None, "generated_utc": None}
    try:
        doc = json.loads((folder / "report.json").read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return entry
    if not isinstance(doc, dict):
        return entry
    variant = doc.get("variant") if isinstance(doc.get("variant"), dict) else None
    sel = doc.get("selection") if isinstance(doc.get("selection"), dict) else None
    runs = doc.get("runs") if isinstance(doc.get("runs"), list) else []
    entry.update(variant=variant.get("id") if variant else None,
                 options=str(variant.get("text", "")) if variant else "",
                 runs=sel.get("runs") if sel else len(runs),
                 of=sel.get("of") if sel else len(runs),
                 generated_utc=doc.get("generated_utc"))
    return entry


def reports_of(run_dir: Path) -> list[dict[str, Any]]:
    """The reports of a run directory: its default report.html, then each variant
    ``reports/<id>/report.html`` (by id)."""
    folders = [run_dir]
    variants = run_dir / "reports"
    if variants.is_dir():
        folders += sorted(p for p in variants.iterdir() if p.is_dir() and not p.is_symlink())
    return [e for f in folders for e in [_report_entry(f)] if e is not None]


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
