"""Output directory layout of ``benchctl run`` (see docs/automation.md).

::

    <output>/<campaign name>/<UTC yyyymmddThhmmssZ>/
        benchctl-run-dir.json    marker: this directory was made by benchctl (campaign, format)
        campaign.yaml            copy of the campaign text
        bench-<name>.yaml        copy of each bench config
        journal.jsonl            append-only event log (benchctl.acquire.journal)
        runs/<index>_<run_id>.h5                      complete runs
        runs/<index>_<run_id>.attempt<k>.failed.h5    failed attempts
        runs/<index>_<run_id>.attempt<k>.aborted.h5   interrupted attempts
        runs/<index>_<run_id>.attempt<k>.rejected.h5  a file moved away from a complete name
        summary.json
    <output>/<campaign name>/latest -> <UTC stamp>       (relative symlink to the newest dir)

``<index>`` is zero-padded to the directory's index width (4 digits, or more when the plan
has more than 10 000 runs; recorded in the marker), so names sort in run order.

Only the ``<index>_<run_id>.h5`` name ever holds a complete run, and a file there is never
rewritten: attempt files get a fresh ``k`` each time, so no two files claim the same run complete.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import secrets
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from benchctl.campaign.spec import RunSpec

LATEST = "latest"
RUNS = "runs"
JOURNAL = "journal.jsonl"
SUMMARY = "summary.json"
CAMPAIGN_COPY = "campaign.yaml"
MARKER = "benchctl-run-dir.json"
MARKER_FORMAT = "benchctl-run-dir"
MARKER_VERSION = 1
#: Digits of the run index in file names unless the plan needs more (backward compatible).
INDEX_WIDTH = 4
STAMP_FORMAT = "%Y%m%dT%H%M%SZ"
_STAMP_RE = re.compile(r"^(\d{8}T\d{6}Z)(?:-(\d+))?$")
_ATTEMPT_RE = re.compile(r"\.attempt(\d+)\.(failed|aborted|rejected)\.h5$")
_ATTEMPT_NAME_RE = re.compile(r"^(\d+_[^.]+)\.attempt(\d+)\.(failed|aborted|rejected)\.h5$")
#: ``.<run or attempt file name>.partial``: what the store writes before its rename.
_PARTIAL_RE = re.compile(
    r"^\.\d{4,}_[A-Za-z0-9]+(\.attempt\d+\.(failed|aborted|rejected))?\.h5\.partial$"
)
#: ``.<name>.<pid>.<token>.tmp`` of :func:`temp_name` for the run directory's own text files.
_TEMP_RE = re.compile(
    r"^\.(campaign\.yaml|summary\.json|bench-[^/]+\.yaml|benchctl-run-dir\.json)"
    r"\.\d+(\.[0-9a-f]+)?\.tmp$"
)


def utc_stamp(now: datetime | None = None) -> str:
    """``yyyymmddThhmmssZ`` of *now* (UTC; default: the current time)."""
    return (now or datetime.now(UTC)).astimezone(UTC).strftime(STAMP_FORMAT)


def campaign_root(output: Path, campaign_name: str) -> Path:
    """``<output>/<campaign name>``."""
    return Path(output) / campaign_name


def index_width(n_runs: int) -> int:
    """Digits of the index in run file names for a plan of *n_runs* runs (at least 4)."""
    return max(INDEX_WIDTH, len(str(max(n_runs - 1, 0))))


def temp_name(path: Path) -> Path:
    """A temporary name next to *path*, unique per process and call:
    ``.<name>.<pid>.<hex>.tmp``."""
    return path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")


def is_store_partial(name: str) -> bool:
    """True for a ``.partial`` name the store writes (a run or attempt file name)."""
    return bool(_PARTIAL_RE.match(name))


def is_own_temp(name: str) -> bool:
    """True for a temporary file name benchctl gives the run directory's text files."""
    return bool(_TEMP_RE.match(name))


def marker_record(campaign_name: str, width: int) -> dict[str, Any]:
    """The marker's content: format, campaign and index width (plus when and by what)."""
    import benchctl

    return {"format": MARKER_FORMAT, "format_version": MARKER_VERSION,
            "campaign": campaign_name, "index_width": width,
            "created_utc": datetime.now(UTC).isoformat(timespec="seconds").replace("+00:00", "Z"),
            "benchctl_version": benchctl.__version__}


def atomic_write_text(path: Path, text: str) -> None:
    """Write *text* to *path* via a unique temporary file + fsync + os.replace.

    The temporary file is removed again if anything fails (e.g. ENOSPC).
    """
    tmp = temp_name(path)
    try:
        with open(tmp, "x", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def write_marker(run_dir: Path, campaign_name: str, width: int) -> None:
    """Write ``benchctl-run-dir.json`` atomically (temp file, fsync, rename)."""
    atomic_write_text(run_dir / MARKER,
                      json.dumps(marker_record(campaign_name, width), indent=2) + "\n")


def create_run_dir(output: Path, campaign_name: str, now: datetime | None = None, *,
                   width: int = INDEX_WIDTH) -> Path:
    """Create a new ``<output>/<campaign>/<stamp>/`` (marker, ``runs/``) and point ``latest`` at it.

    Two runs started in the same second get ``<stamp>-1``, ``<stamp>-2``… (never a shared dir).
    The marker is written before ``runs/`` and the ``latest`` link, so a directory ``latest``
    points at is always marked. The link is replaced atomically (temporary name + os.replace).
    """
    root = campaign_root(output, campaign_name)
    root.mkdir(parents=True, exist_ok=True)
    stamp = utc_stamp(now)
    candidate, n = root / stamp, 0
    while True:
        try:
            candidate.mkdir()
            break
        except FileExistsError:
            n += 1
            candidate = root / f"{stamp}-{n}"
    write_marker(candidate, campaign_name, width)
    (candidate / RUNS).mkdir()
    update_latest(root, candidate)
    return candidate


def update_latest(root: Path, target: Path) -> None:
    """Point ``<root>/latest`` at *target* (relative link, replaced atomically)."""
    tmp = root / f".{LATEST}.{os.getpid()}.{time.monotonic_ns()}"
    os.symlink(target.name, tmp)
    try:
        os.replace(tmp, root / LATEST)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def find_latest(root: Path, campaign_name: str | None = None) -> Path | None:
    """The newest run directory under a campaign folder, or None.

    *root* is ``<output>/<campaign>`` (or ``<output>`` with *campaign_name*), or a run directory
    itself (returned as is). Prefers the ``latest`` symlink; falls back to the lexically newest
    stamp directory when the link is missing or dangling.
    """
    root = Path(root)
    if campaign_name is not None:
        root = root / campaign_name
    if (root / MARKER).exists() or (root / JOURNAL).exists() or (root / RUNS).is_dir():
        return root
    link = root / LATEST
    if link.is_symlink() or link.is_dir():
        target = link.resolve()
        if target.is_dir():
            return target
    stamps = stamp_dirs(root)
    return stamps[-1] if stamps else None


def campaign_copy_for(path: Path) -> Path | None:
    """The ``campaign.yaml`` copy of a results directory, or of the run file ``path`` is in."""
    for d in (path, path.parent, path.parent.parent):
        if (d / CAMPAIGN_COPY).is_file():
            return d / CAMPAIGN_COPY
    return None


def stamp_key(name: str) -> tuple[str, int, str]:
    """Sort key of a run directory name by its campaign stamp: ``<stamp>`` < ``<stamp>-1`` <
    ``<stamp>-2`` < … < ``<stamp>-10`` (a name that is not a stamp sorts before every stamp)."""
    m = _STAMP_RE.match(name)
    return (m.group(1), int(m.group(2) or 0), "") if m else ("", -1, name)


def stamp_dirs(root: Path) -> list[Path]:
    """The ``<UTC stamp>`` directories of a campaign folder, oldest first by stamp ([] if
    none)."""
    if not Path(root).is_dir():
        return []
    return sorted((p for p in Path(root).iterdir()
                   if _STAMP_RE.match(p.name) and p.is_dir() and not p.is_symlink()),
                  key=lambda p: stamp_key(p.name))


def _prefix(spec: RunSpec, width: int) -> str:
    return f"{spec.index:0{width}d}_{spec.run_id}"


def run_file_name(spec: RunSpec, width: int = INDEX_WIDTH) -> str:
    """File name of a complete run: ``<index>_<run_id>.h5`` (index zero-padded to *width*)."""
    return f"{_prefix(spec, width)}.h5"


def attempt_file_name(spec: RunSpec, attempt: int, status: str, width: int = INDEX_WIDTH) -> str:
    """File name of an attempt: ``<index>_<run_id>.attempt<k>.<status>.h5``.

    *status*: ``failed``, ``aborted``, or ``rejected`` (a file ``--resume`` moved away from the
    complete name because it was not a complete run file of that run).
    """
    return f"{_prefix(spec, width)}.attempt{attempt}.{status}.h5"


def next_attempt_number(runs_dir: Path, spec: RunSpec, width: int = INDEX_WIDTH) -> int:
    """1 + the highest attempt number already on disk for this run (1 if none).

    Attempt numbers continue across resumes, so an attempt file is never overwritten.
    """
    prefix = f"{_prefix(spec, width)}.attempt"
    highest = 0
    if runs_dir.is_dir():
        for p in runs_dir.iterdir():
            if p.name.startswith(prefix):
                m = _ATTEMPT_RE.search(p.name)
                if m:
                    highest = max(highest, int(m.group(1)))
    return highest + 1


def highest_attempts(runs_dir: Path) -> dict[str, int]:
    """``<index>_<run_id>`` -> highest attempt number on disk, from one listing of *runs_dir*
    (the executor's start values; :func:`next_attempt_number` lists the folder per call)."""
    out: dict[str, int] = {}
    if runs_dir.is_dir():
        for p in runs_dir.iterdir():
            m = _ATTEMPT_NAME_RE.match(p.name)
            if m:
                out[m.group(1)] = max(out.get(m.group(1), 0), int(m.group(2)))
    return out
