"""The result of applying one filter, and the block reader shared by the causal filters."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from benchctl.analysis._base import DEFAULT_CHUNK, Result, SampleSource, _jsonable, iter_blocks


@dataclass(frozen=True)
class FilteredRecord(Result):
    """One filter applied to one record.

    ``samples_g``: the filtered record (float64, g, same length and rate as the input; left
    out of :meth:`to_dict`). ``label``: report name (:func:`filter_label`); ``spec``: the
    parameters (JSON); ``causal``: output[n] depends on input[0..n] only; ``identity``: the
    parameters make the filter the identity (output == input). ``delay_s`` / ``bandwidth_hz``:
    nominal group delay at DC (s) and −3 dB bandwidth (Hz) where they follow from the
    parameters alone (``None``: data-dependent, measure with ``filter_response``);
    ``description``: one line on what the filter does and its delay/bandwidth; ``details``:
    family-specific numbers (gains, thresholds, final weights, …; JSON types).
    """

    name: str
    label: str
    spec: dict[str, Any]
    rate_hz: float
    n_samples: int
    causal: bool
    identity: bool
    delay_s: float | None
    bandwidth_hz: float | None
    description: str
    samples_g: np.ndarray = field(repr=False)
    details: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON types, without the (long) ``samples_g`` array (never converted: a 138 M-sample
        record as a Python list would take minutes and gigabytes)."""
        return {f.name: _jsonable(getattr(self, f.name)) for f in fields(self)
                if f.name != "samples_g"}


def float_blocks(
    source: SampleSource, scale: float, chunk: int = DEFAULT_CHUNK
) -> Iterator[tuple[int, np.ndarray]]:
    """``(offset, block)`` with each block converted to float64 g (``scale`` g per unit)."""
    for a, block in iter_blocks(source, chunk):
        x = np.asarray(block, dtype=np.float64)
        yield a, (x * scale if scale != 1.0 else x)


def first_value(source: SampleSource, scale: float) -> float:
    """The first sample in g (the causal offset of the predictors)."""
    return float(np.asarray(source[0:1], dtype=np.float64)[0]) * scale


def run_blocks(
    source: SampleSource, scale: float, chunk: int,
    step: Callable[[np.ndarray, np.ndarray], None],
) -> np.ndarray:
    """Stream ``source`` through ``step(x_block, out_block)`` (state kept by the caller)."""
    out = np.empty(len(source), dtype=np.float64)
    for a, x in float_blocks(source, scale, chunk):
        step(np.ascontiguousarray(x), out[a : a + x.size])
    return out


def copy_g(source: SampleSource, scale: float, chunk: int = DEFAULT_CHUNK) -> np.ndarray:
    """The source as float64 g (the identity filter's output)."""
    out = np.empty(len(source), dtype=np.float64)
    for a, x in float_blocks(source, scale, chunk):
        out[a : a + x.size] = x
    return out


def one_pole_bandwidth_hz(gain: float, rate_hz: float) -> float:
    """−3 dB frequency (Hz) of y[n] = (1-G) y[n-1] + G x[n] (G = ``gain``), or Nyquist."""
    a = 1.0 - gain
    if a <= 0.0:
        return rate_hz / 2.0
    c = 1.0 - gain**2 / (2.0 * a)
    return float(np.arccos(max(-1.0, c)) / (2.0 * np.pi) * rate_hz)
