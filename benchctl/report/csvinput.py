"""Reading one numeric column of a CSV recording (``benchctl analyze FILE.csv``).

Errors are one line with file:line:col (1-based) and exit 2: missing file, no header, unknown
column (the available ones are listed), a non-numeric value, fewer than two samples.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import TextIO

import numpy as np

from benchctl.errors import ConfigError


def read_column(path: Path, column: str) -> np.ndarray:
    """The values of ``column`` as float64 (header row required; blank lines skipped)."""
    name = str(path)
    if not path.is_file():
        raise ConfigError(f"{name}: file not found")
    try:
        with open(path, encoding="utf-8-sig", newline="") as fh:
            return _read(fh, name, column)
    except OSError as exc:
        raise ConfigError(f"{name}: cannot read: {exc.strerror or exc}") from None


def _read(fh: TextIO, name: str, column: str) -> np.ndarray:
    """Parse an open CSV file (see :func:`read_column`)."""
    reader = csv.reader(fh)
    try:
        header = next(reader)
    except StopIteration:
        raise ConfigError(f"{name}:1:1: empty file (expected a header row)") from None
    except (csv.Error, UnicodeDecodeError) as exc:
        raise ConfigError(f"{name}:1:1: not a CSV text file ({exc})") from None
    names = [h.strip() for h in header]
    if column not in names:
        raise ConfigError(f"{name}:1:1: --column {column!r} not in the header "
                          f"(allowed: {', '.join(names)})")
    col = names.index(column)
    values: list[float] = []
    try:
        for row in reader:
            if not row:
                continue
            try:
                v = float(row[col])
            except (IndexError, ValueError):
                cell = row[col] if col < len(row) else ""
                start = sum(len(c) + 1 for c in row[:col]) + 1
                raise ConfigError(
                    f"{name}:{reader.line_num}:{start}: {column}: {cell!r} is not a number"
                ) from None
            if not math.isfinite(v):
                raise ConfigError(f"{name}:{reader.line_num}:1: {column}: {v} is not finite")
            values.append(v)
    except (csv.Error, UnicodeDecodeError) as exc:
        raise ConfigError(f"{name}:{reader.line_num}:1: not CSV text ({exc})") from None
    if len(values) < 2:
        raise ConfigError(f"{name}: column {column!r} has {len(values)} values (need >= 2)")
    return np.asarray(values, dtype=np.float64)
