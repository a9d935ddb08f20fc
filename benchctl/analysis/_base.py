"""Shared helpers: JSON-able frozen result dataclasses and chunked sample sources.

A *sample source* is anything with ``len()`` and slicing that returns a 1-D numpy array: a numpy
array, an ``h5py.Dataset``, a ``numpy.memmap``. Analysis functions read it in blocks of
``chunk`` samples and convert each block to float64 on its own, so a 138 M-sample int16 record
never exists as one float64 copy except where an algorithm needs it (the Allan phase array).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from typing import Any, Protocol

import numpy as np

DEFAULT_CHUNK = 1 << 22


class SampleSource(Protocol):
    """1-D sliceable sample container (numpy array, h5py dataset, memmap)."""

    def __len__(self) -> int: ...

    def __getitem__(self, key: slice, /) -> Any: ...


def _jsonable(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, np.ndarray):
        return [_jsonable(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


class Result:
    """Mixin for frozen result dataclasses: ``to_dict()`` gives plain JSON types.

    Arrays become lists, non-finite floats become ``None``.
    """

    def to_dict(self) -> dict[str, Any]:
        out = _jsonable(self)
        assert isinstance(out, dict)
        return out


def iter_blocks(
    source: SampleSource, chunk: int = DEFAULT_CHUNK, start: int = 0, stop: int | None = None
) -> Iterator[tuple[int, np.ndarray]]:
    """Yield ``(offset, block)`` over ``source[start:stop]`` as numpy arrays (native dtype)."""
    n = len(source) if stop is None else stop
    for a in range(start, n, chunk):
        yield a, np.asarray(source[a : min(a + chunk, n)])


def as_array(source: SampleSource) -> np.ndarray:
    """The whole source as a numpy array (no copy when it already is one)."""
    return source if isinstance(source, np.ndarray) else np.asarray(source[0 : len(source)])


def source_mean(source: SampleSource, chunk: int = DEFAULT_CHUNK) -> float:
    """Mean of a source in its own units, accumulated in float64 block by block."""
    total = 0.0
    n = 0
    for _, block in iter_blocks(source, chunk):
        total += float(np.sum(block, dtype=np.float64))
        n += block.size
    if n == 0:
        raise ValueError("empty sample source")
    return total / n
