"""Reading numeric columns of a CSV recording (``benchctl analyze FILE.csv``).

Errors are one line with file:line:col (1-based) and exit 2: missing file, no header, unknown
column (the available ones are listed), a non-numeric or non-finite value, a non-integer value
in an integer column, fewer rows than required.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import numpy as np

from benchctl.errors import ConfigError


@dataclass(frozen=True)
class ColumnSpec:
    """One column to read. ``option``: the CLI option naming it (for errors); ``allowed``: what
    a cell may hold (for errors); ``integer``: cells must hold whole numbers; ``relative``:
    return the values minus the first one (exact for integer cells, e.g. epoch nanoseconds)."""

    option: str
    name: str
    allowed: str = "a number"
    integer: bool = False
    relative: bool = False


def read_column(path: Path, column: str) -> np.ndarray:
    """The values of ``column`` as float64 (header row required; blank lines skipped)."""
    return read_columns(path, [ColumnSpec("--column", column)])[0]


def read_columns(path: Path, specs: list[ColumnSpec], min_rows: int = 2) -> list[np.ndarray]:
    """The values of each column of ``specs`` as float64, in order (one entry per data row;
    blank lines skipped). ConfigError (one line) on any problem."""
    name = str(path)
    if not path.is_file():
        raise ConfigError(f"{name}: file not found")
    try:
        with open(path, encoding="utf-8-sig", newline="") as fh:
            return _read(fh, name, specs, min_rows)
    except OSError as exc:
        raise ConfigError(f"{name}: cannot read: {exc.strerror or exc}") from None


def _read(fh: TextIO, name: str, specs: list[ColumnSpec], min_rows: int) -> list[np.ndarray]:
    """Parse an open CSV file (see :func:`read_columns`)."""
    reader = csv.reader(fh)
    try:
        header = next(reader)
    except StopIteration:
        raise ConfigError(f"{name}:1:1: empty file (expected a header row)") from None
    except (csv.Error, UnicodeDecodeError) as exc:
        raise ConfigError(f"{name}:1:1: not a CSV text file ({exc})") from None
    names = [h.strip() for h in header]
    cols = []
    for spec in specs:
        if spec.name not in names:
            raise ConfigError(f"{name}:1:1: {spec.option} {spec.name!r} not in the header "
                              f"(allowed: {', '.join(names)})")
        cols.append(names.index(spec.name))
    values: list[list[int | float]] = [[] for _ in specs]
    exact = [s.relative for s in specs]  # try int() while a relative column holds only ints
    try:
        for row in reader:
            if not row:
                continue
            for k, (spec, col, out) in enumerate(zip(specs, cols, values, strict=True)):
                v = _value(row, col, spec, name, reader.line_num, exact[k])
                exact[k] = exact[k] and type(v) is int
                out.append(v)
    except (csv.Error, UnicodeDecodeError) as exc:
        raise ConfigError(f"{name}:{reader.line_num}:1: not CSV text ({exc})") from None
    n = len(values[0]) if values else 0
    if n < min_rows:
        what = (f"column {specs[0].name!r} has" if len(specs) == 1 else
                "columns " + ", ".join(repr(s.name) for s in specs) + " have")
        raise ConfigError(f"{name}: {what} {n} values (need >= {min_rows})")
    return [_array(v, s.relative) for v, s in zip(values, specs, strict=True)]


def _value(row: list[str], col: int, spec: ColumnSpec, name: str, line: int,
           exact: bool) -> int | float:
    """The number in ``row[col]`` (``exact``: an ``int`` for integer literals); ConfigError
    naming file:line:col otherwise."""
    cell = row[col] if col < len(row) else ""
    try:
        if exact:
            try:
                return int(cell)
            except ValueError:
                pass
        v = float(cell)
    except ValueError:
        start = sum(len(c) + 1 for c in row[:col]) + 1
        raise ConfigError(f"{name}:{line}:{start}: {spec.name}: {cell!r} is not a number "
                          f"(allowed: {spec.allowed})") from None
    if not math.isfinite(v) or (spec.integer and not v.is_integer()):
        start = sum(len(c) + 1 for c in row[:col]) + 1
        what = "is not finite" if not math.isfinite(v) else "is not an integer"
        raise ConfigError(f"{name}:{line}:{start}: {spec.name}: {cell!r} {what} "
                          f"(allowed: {spec.allowed})")
    return v


def _array(values: list[int | float], relative: bool) -> np.ndarray:
    """float64 array; ``relative``: minus the first value, exact for Python ints."""
    if relative and values:
        first = values[0]
        if isinstance(first, int) and all(type(v) is int for v in values):
            return np.asarray([v - first for v in values], dtype=np.float64)
        a = np.asarray(values, dtype=np.float64)
        return a - a[0]
    return np.asarray(values, dtype=np.float64)
