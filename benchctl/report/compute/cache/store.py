"""The result cache of a results directory: one ``.npz`` file per run result.

Entries live in ``<results dir>/.cache/`` as ``<run file stem>.<key prefix>.npz``: the arrays of
the encoded report (:mod:`benchctl.report.compute.cache.codec`) plus ``meta``, a UTF-8 JSON
document with the format, the full key, the tree and a SHA-256 over the tree and every array
(dtype, shape, bytes). Loading checks all of it: a truncated, bit-rotted, foreign or crafted
file is ignored (and later overwritten), never trusted; ``np.load`` runs with
``allow_pickle=False``. Writes are atomic (a temp name unique per writer, fsync, ``os.replace``,
directory fsync), so concurrent reports of one directory leave only whole entries; the last
rename wins. Each run keeps its :data:`KEEP` most recent entries (e.g. two settings toggled).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from benchctl.report.compute.cache import codec
from benchctl.report.files import temp_path
from benchctl.report.model import RunReport

FORMAT = "benchctl-result-cache"
#: the folder of a results directory that holds the entries
FOLDER = ".cache"
#: entries kept per run file (the newest)
KEEP = 4
#: characters of the key in an entry's file name
NAME_KEY = 32
_ENTRY = re.compile(rf"^[0-9a-f]{{{NAME_KEY}}}\.npz$")


def _digest(text: bytes, arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256(text)
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"\0{name}\0{a.dtype.str}\0{a.shape}\0".encode())
        h.update(a.tobytes())
    return h.hexdigest()


class ResultCache:
    """Entries of one results directory (``folder`` = its ``.cache``). ``hits``/``misses``
    count lookups; ``write_error`` is the first reason an entry could not be written (e.g. a
    read-only directory: the report still works, uncached)."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)
        self.hits = 0
        self.misses = 0
        self.write_error: str | None = None

    def path_for(self, run_file: Path, key: str) -> Path:
        """Where the entry of ``run_file`` with ``key`` lives."""
        return self.folder / f"{Path(run_file).stem}.{key[:NAME_KEY]}.npz"

    def load(self, run_file: Path, key: str) -> RunReport | None:
        """The cached report of ``run_file`` under ``key`` (its ``path`` set to
        ``run_file``), or None when there is no valid entry."""
        report = self._read(self.path_for(run_file, key), key)
        if report is None:
            self.misses += 1
            return None
        self.hits += 1
        report.path = str(run_file)
        return report

    def _read(self, path: Path, key: str) -> RunReport | None:
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {name: z[name] for name in z.files}
            meta_bytes = arrays.pop("meta").tobytes()
            meta = json.loads(meta_bytes.decode("utf-8"))
            if not isinstance(meta, dict) or meta.get("format") != FORMAT or (
                    meta.get("key") != key):
                return None
            tree = json.dumps(meta.get("tree"), sort_keys=True, allow_nan=True).encode()
            if meta.get("sha256") != _digest(tree, arrays):
                return None
            return codec.decode(meta["tree"], arrays)
        except Exception:  # anything a missing, damaged or foreign file raises: recompute
            return None

    def save(self, run_file: Path, key: str, report: RunReport) -> bool:
        """Store ``report`` for ``run_file`` under ``key``; False (and ``write_error`` set)
        when it cannot be stored. Older entries of the run beyond :data:`KEEP` are removed."""
        try:
            tree, arrays = codec.encode(report)
        except codec.CodecError as exc:
            self.write_error = self.write_error or str(exc)
            return False
        text = json.dumps(tree, sort_keys=True, allow_nan=True).encode()
        meta = {"format": FORMAT, "key": key, "tree": tree, "sha256": _digest(text, arrays)}
        blob = np.frombuffer(json.dumps(meta, allow_nan=True).encode("utf-8"), dtype=np.uint8)
        path = self.path_for(run_file, key)
        try:
            self.folder.mkdir(exist_ok=True)
            _write_atomic(path, {**arrays, "meta": blob})
        except OSError as exc:
            self.write_error = self.write_error or (
                f"{self.folder}: {exc.strerror or ' '.join(str(exc).split())}")
            return False
        self._prune(Path(run_file).stem)
        return True

    def _prune(self, stem: str) -> None:
        entries: list[tuple[int, Path]] = []
        with contextlib.suppress(OSError):
            for p in self.folder.iterdir():
                if p.name.startswith(f"{stem}.") and _ENTRY.match(p.name[len(stem) + 1:]):
                    with contextlib.suppress(OSError):
                        entries.append((p.stat().st_mtime_ns, p))
        for _, p in sorted(entries, reverse=True)[KEEP:]:
            with contextlib.suppress(OSError):
                p.unlink()

    def summary(self) -> dict[str, Any]:
        """``{folder, reused, analysed, write_error}`` of this report's lookups."""
        return {"folder": str(self.folder), "reused": self.hits, "analysed": self.misses,
                "write_error": self.write_error}


def _write_atomic(path: Path, arrays: dict[str, np.ndarray]) -> None:
    tmp = temp_path(path)
    try:
        with open(tmp, "xb") as fh:
            np.savez(fh, **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()
    with contextlib.suppress(OSError):
        fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def cache_for(results_dir: Path) -> ResultCache:
    """The cache of a results directory (``<results_dir>/.cache``; created on first write)."""
    return ResultCache(Path(results_dir) / FOLDER)
