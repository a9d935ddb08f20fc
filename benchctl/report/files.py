"""Atomic writing of the report's files (report.html/json, summary.csv, curves.h5, --out).

Every file is written to a temporary name unique per writer (pid + random token), fsync'd and
renamed with os.replace; :func:`write_files` does that for a set of files together so a new
report.html never sits beside an old report.json (see its docstring).
"""

from __future__ import annotations

import contextlib
import os
import secrets
import signal
from collections.abc import Sequence
from pathlib import Path


def temp_path(path: Path) -> Path:
    """A temporary name next to *path*, unique per writer (pid + random token)."""
    return path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(6)}.tmp")


def _write_temp(path: Path, text: str) -> Path:
    """*text* into a fresh temporary file next to *path*, fsync'd; returns the temp path."""
    tmp = temp_path(path)
    try:
        with open(tmp, "x", encoding="utf-8", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    return tmp


def _fsync_dir(folder: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def write_files(files: Sequence[tuple[Path, str]]) -> list[Path]:
    """Write several files as one set: every text goes to its own temporary file (unique per
    writer, fsync'd) first; only then are all renamed into place, one right after the other,
    with SIGINT/SIGTERM held back. A failure or signal before the renames leaves every old file
    as it was and removes the temporary files; concurrent writers never share a temp name."""
    temps: list[Path] = []
    try:
        for path, text in files:
            temps.append(_write_temp(path, text))
        blocked = {signal.SIGINT, signal.SIGTERM}
        old = signal.pthread_sigmask(signal.SIG_BLOCK, blocked)
        try:
            for tmp, (path, _) in zip(temps, files, strict=True):
                os.replace(tmp, path)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
    except BaseException:
        for tmp in temps:
            with contextlib.suppress(OSError):
                tmp.unlink()
        raise
    for folder in {path.parent for path, _ in files}:
        _fsync_dir(folder)
    return [path for path, _ in files]


def atomic_write_text(path: Path, text: str) -> Path:
    """Write one text file atomically (unique temp file, fsync, os.replace, dir fsync)."""
    return write_files([(path, text)])[0]
