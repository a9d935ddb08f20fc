"""A :class:`benchctl.report.model.RunReport` as a JSON tree plus numpy arrays, and back.

No pickle: a cache entry is data only, so a foreign or crafted entry can at worst fail to
decode (then it is recomputed), never run code. What the tree may hold: JSON scalars (floats
exactly, ``NaN``/``Infinity`` included), lists, tuples, dicts (any scalar keys, order kept),
numpy arrays and scalars (stored in the arrays, dtype exact), and the report's own dataclasses
(:data:`DATACLASSES`). Anything else raises :class:`CodecError` when encoding (the entry is
then not written) or decoding (the entry is then ignored).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from benchctl.report.compute.curves import Curve
from benchctl.report.model import (
    CampaignReport,
    ExpectationResult,
    FitTerm,
    MechanismVerdict,
    ModeEvidence,
    RunReport,
    Series,
    Uncertainty,
)

#: the dataclasses an entry may contain, by the name stored in the tree (the campaign-level
#: ones for the stored report of :mod:`benchctl.report.compute.cache.report_entry`)
DATACLASSES: dict[str, type] = {c.__name__: c for c in (
    RunReport, Series, Uncertainty, FitTerm, Curve, CampaignReport, ExpectationResult,
    MechanismVerdict, ModeEvidence)}
_TAGS = ("__a__", "__t__", "__m__", "__d__")


class CodecError(ValueError):
    """A value the cache cannot store, or an entry that is not one of ours."""


class _Encoder:
    def __init__(self) -> None:
        self.arrays: dict[str, np.ndarray] = {}

    def array(self, a: np.ndarray) -> dict[str, str]:
        if a.dtype.hasobject:
            raise CodecError(f"array of dtype {a.dtype} cannot be cached")
        name = f"a{len(self.arrays)}"
        self.arrays[name] = a
        return {"__a__": name}

    def value(self, v: Any) -> Any:
        if v is None or isinstance(v, bool | str):
            return v
        if isinstance(v, np.ndarray | np.generic):  # before int/float: np.float64 is a float
            return self.array(np.asarray(v))
        if isinstance(v, int | float):
            return v
        if isinstance(v, list):
            return [self.value(x) for x in v]
        if isinstance(v, tuple):
            return {"__t__": [self.value(x) for x in v]}
        if isinstance(v, dict):
            if all(isinstance(k, str) and k not in _TAGS for k in v):
                return {k: self.value(x) for k, x in v.items()}
            return {"__m__": [[self.value(k), self.value(x)] for k, x in v.items()]}
        name = type(v).__name__
        if dataclasses.is_dataclass(v) and DATACLASSES.get(name) is type(v):
            return {"__d__": name, "f": {f.name: self.value(getattr(v, f.name))
                                         for f in dataclasses.fields(v)}}
        raise CodecError(f"a {name} cannot be cached")


def encode(report: Any) -> tuple[Any, dict[str, np.ndarray]]:
    """(JSON-ready tree, arrays by name) of ``report`` (a RunReport, or a CampaignReport);
    CodecError for what it cannot store."""
    enc = _Encoder()
    tree = enc.value(report)
    return tree, enc.arrays


def _decode(v: Any, arrays: dict[str, np.ndarray]) -> Any:
    if v is None or isinstance(v, bool | str | int | float):
        return v
    if isinstance(v, list):
        return [_decode(x, arrays) for x in v]
    if not isinstance(v, dict):
        raise CodecError(f"unexpected {type(v).__name__} in a cache entry")
    if "__a__" in v:
        a = arrays[v["__a__"]]
        return a[()] if a.ndim == 0 else a
    if "__t__" in v:
        return tuple(_decode(x, arrays) for x in v["__t__"])
    if "__m__" in v:
        return {_hashable(_decode(k, arrays)): _decode(x, arrays) for k, x in v["__m__"]}
    if "__d__" in v:
        cls = DATACLASSES.get(v["__d__"])
        if cls is None or not isinstance(v.get("f"), dict):
            raise CodecError(f"unknown type {v['__d__']!r} in a cache entry")
        return cls(**{k: _decode(x, arrays) for k, x in v["f"].items()})
    return {k: _decode(x, arrays) for k, x in v.items()}


def _hashable(k: Any) -> Any:
    if isinstance(k, list | dict | np.ndarray):
        raise CodecError("unhashable mapping key in a cache entry")
    return k


def decode(tree: Any, arrays: dict[str, np.ndarray], cls: type = RunReport) -> Any:
    """The ``cls`` (a RunReport by default) of an :func:`encode` result; CodecError when it
    is not one."""
    try:
        report = _decode(tree, arrays)
    except (KeyError, TypeError, AttributeError) as exc:
        raise CodecError(f"not a cache entry ({type(exc).__name__}: {exc})") from None
    if not isinstance(report, cls):
        raise CodecError(f"a cache entry holds no {cls.__name__}")
    return report
