"""The report-level cache: a report whose inputs did not change is not written again.

A report's files (curves.h5, report.html, report.json, summary.csv) follow from its inputs:
every run file of the results directory (name, size, mtime in ns, SHA-256 of its bytes), the
campaign.yaml copy (the same), the options (``--set`` values as given, ``--filter`` specs as
validated, ``--only``/``-k`` as given), the output folder (``--out`` or the default), the
results directory as named and as resolved, and the code: the run cache's
:func:`benchctl.report.compute.cache.key.code_identity` (format, benchctl version, SHA-256 of
the package's sources, library versions) plus the Python version, the host and the git commit
the report states in its provenance. Their SHA-256 (:func:`report_key`) is written into
report.json as ``cache_key``, beside ``files_sha256`` (the SHA-256 of the other three files).

With the result cache on, the report also stores ``<results dir>/.cache/report.<key>.npz``:
the key, the output folder, the SHA-256 of all four files, the report without its plot data
(enough to print the terminal table again) and the ``--check`` verdict's text. A later report
with the same key re-uses the files when every one of them is still there, byte for byte
(:func:`find_current`): it prints the stored report and verdict instead of analysing,
drawing and writing. Anything missing, altered or different -> None: the normal path.

Importing this module (and everything :func:`find_current` needs) loads neither scipy nor
matplotlib (tests/test_report_current.py checks it in a fresh process).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import platform
import socket
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from benchctl.report.compute.cache import codec
from benchctl.report.compute.cache.key import code_identity, file_identity
from benchctl.report.compute.cache.store import FOLDER, _digest, _write_atomic
from benchctl.report.model import CampaignReport

FORMAT = "benchctl-report-cache"
#: bump when the key's inputs or the stored state change meaning
REPORT_FORMAT = 1
#: stored reports kept in a cache folder (the newest; one per key: settings, variants, --out)
KEEP = 8
#: file name prefix of a stored report in the cache folder (run entries start with an index)
PREFIX = "report."
#: the files a report writes, in the order they are written and listed
FILES = ("curves.h5", "report.html", "report.json", "summary.csv")
JSON_NAME = "report.json"


def sha256_file(path: Path) -> str:
    """Hex SHA-256 of a file's bytes (OSError when unreadable)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(1 << 22):
            h.update(block)
    return h.hexdigest()


def _selection(selection: Any) -> dict[str, Any] | None:
    if selection is None or not selection.active:
        return None
    return {"only": selection.only_text, "k": list(selection.exprs)}


def inputs_digest(folder: Path, paths: Sequence[Path], campaign_copy: Path | None,
                  sets: dict[str, Any] | None, filters: Sequence[Any],
                  selection: Any) -> str | None:
    """Hex SHA-256 of everything a report of ``folder`` follows from but its output folder
    (module docstring); None when a file cannot be read (then nothing is re-used)."""
    from benchctl.acquire.store import source_commit

    try:
        files = [[str(p), file_identity(Path(p))] for p in paths]
        copy = None if campaign_copy is None else [str(campaign_copy),
                                                   file_identity(Path(campaign_copy))]
        resolved = str(Path(folder).resolve())
    except OSError:
        return None
    doc = {"format": REPORT_FORMAT, "code": code_identity(),
           "python": platform.python_version(), "host": socket.gethostname(),
           "commit": source_commit(), "results_dir": str(folder), "resolved": resolved,
           "run_files": files, "campaign_copy": copy, "sets": dict(sets or {}),
           "filters": [f.model_dump(mode="json") for f in filters],
           "selection": _selection(selection)}
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def report_key(inputs: str | None, out: Path | None) -> str | None:
    """The report-level key: ``inputs`` (:func:`inputs_digest`) and the output folder as asked
    for (``--out``, resolved; None: the default one, which the inputs determine) and the
    working directory (the printed paths are relative to it)."""
    if inputs is None:
        return None
    where = None if out is None else str(Path(out).resolve())
    # the working directory too: the paths the report prints are relative to it
    text = json.dumps({"inputs": inputs, "out": where, "cwd": os.getcwd()}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def slim(report: CampaignReport) -> CampaignReport:
    """``report`` without what only the page and curves.h5 draw from (figures, plot arrays,
    curves, the campaign text): what the terminal table and notes print is kept."""
    runs = [dataclasses.replace(r, excerpt=None, psd=None, adev=None, adev_fits={},
                                curves={}, svgs={}, campaign_text="") for r in report.runs]
    return dataclasses.replace(report, runs=runs, mismatch=None, waterfall=None, comb_sweep=None)


@dataclass
class StoredReport:
    """A report as stored beside its key: where its files are, their SHA-256, the report to
    print and its ``--check`` verdict (the text printed and whether it failed)."""

    key: str
    folder: Path
    files: dict[str, str]
    report: CampaignReport
    check_text: str
    check_failed: bool

    @property
    def paths(self) -> list[Path]:
        return [self.folder / n for n in FILES if n in self.files]


def entry_path(cache_folder: Path, key: str) -> Path:
    return Path(cache_folder) / f"{PREFIX}{key[:32]}.npz"


def save(cache_folder: Path, stored: StoredReport) -> str | None:
    """Store ``stored`` in ``cache_folder`` (atomic); the reason when it could not be."""
    try:
        tree, arrays = codec.encode(slim(stored.report))
    except codec.CodecError as exc:
        return str(exc)
    text = json.dumps(tree, sort_keys=True, allow_nan=True).encode()
    meta = {"format": FORMAT, "key": stored.key, "folder": str(stored.folder),
            "files": stored.files, "check_text": stored.check_text,
            "check_failed": stored.check_failed, "tree": tree,
            "sha256": _digest(text + _state_bytes(str(stored.folder), stored.files,
                                                  stored.check_text, stored.check_failed),
                              arrays)}
    blob = np.frombuffer(json.dumps(meta, allow_nan=True).encode("utf-8"), dtype=np.uint8)
    try:
        Path(cache_folder).mkdir(exist_ok=True)
        _write_atomic(entry_path(cache_folder, stored.key), {**arrays, "meta": blob})
    except OSError as exc:
        return f"{cache_folder}: {exc.strerror or ' '.join(str(exc).split())}"
    _prune(Path(cache_folder))
    return None


def _state_bytes(folder: str, files: dict[str, str], check_text: str,
                 check_failed: bool) -> bytes:
    return json.dumps([folder, files, check_text, check_failed], sort_keys=True).encode()


def _prune(folder: Path) -> None:
    entries: list[tuple[int, Path]] = []
    with contextlib.suppress(OSError):
        for p in folder.glob(f"{PREFIX}*.npz"):
            with contextlib.suppress(OSError):
                entries.append((p.stat().st_mtime_ns, p))
    for _, p in sorted(entries, reverse=True)[KEEP:]:
        with contextlib.suppress(OSError):
            p.unlink()


def load(cache_folder: Path, key: str) -> StoredReport | None:
    """The report stored under ``key``, or None (missing, damaged, foreign, another key)."""
    try:
        with np.load(entry_path(cache_folder, key), allow_pickle=False) as z:
            arrays = {name: z[name] for name in z.files}
        meta = json.loads(arrays.pop("meta").tobytes().decode("utf-8"))
        if not isinstance(meta, dict) or meta.get("format") != FORMAT or meta.get("key") != key:
            return None
        files = meta["files"]
        if not (isinstance(files, dict) and set(files) == set(FILES)
                and all(isinstance(v, str) for v in files.values())):
            return None
        state = _state_bytes(meta["folder"], files, meta["check_text"], meta["check_failed"])
        tree = json.dumps(meta["tree"], sort_keys=True, allow_nan=True).encode()
        if meta.get("sha256") != _digest(tree + state, arrays):
            return None
        stored = StoredReport(key=key, folder=Path(meta["folder"]), files=dict(files),
                              report=codec.decode(meta["tree"], arrays, CampaignReport),
                              check_text=str(meta["check_text"]),
                              check_failed=bool(meta["check_failed"]))
        return stored
    except Exception:  # anything a missing, damaged or foreign file raises: the normal path
        return None


def files_current(stored: StoredReport) -> bool:
    """True when every file of ``stored`` is in its folder with the recorded SHA-256 and
    report.json names the same key and the same SHA-256 of the others."""
    try:
        for name, sha in stored.files.items():
            if sha256_file(stored.folder / name) != sha:
                return False
        doc = json.loads((stored.folder / JSON_NAME).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    others = {k: v for k, v in stored.files.items() if k != JSON_NAME}
    return (isinstance(doc, dict) and doc.get("cache_key") == stored.key
            and doc.get("files_sha256") == others)


def find_current(results_dir: Path | None, out: Path | None, sets: dict[str, Any] | None,
                 filters: Sequence[Any], selection: Any) -> StoredReport | None:
    """The stored report whose files in its output folder are current for a report of
    ``results_dir`` with these options (nothing changed since they were written), or None:
    then the report is made the normal way."""
    from benchctl.acquire.outdir import campaign_copy_for
    from benchctl.errors import ConfigError
    from benchctl.report.compute import batch

    try:
        folder = batch.resolve_results_dir(results_dir)
        paths = batch.discover_run_files(folder)
    except (ConfigError, OSError):
        return None
    if not paths:
        return None
    key = report_key(inputs_digest(folder, paths, campaign_copy_for(folder), sets, filters,
                                   selection), out)
    if key is None:
        return None
    stored = load(Path(folder) / FOLDER, key)
    if stored is None or not files_current(stored):
        return None
    return stored
