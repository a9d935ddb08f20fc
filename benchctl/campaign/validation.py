"""Validating loaded YAML against a pydantic model, with one located line per problem.

:func:`validate_model` turns pydantic errors into ``file:line:col: field.path: problem
(allowed ...)`` :class:`benchctl.errors.ConfigError` messages, using the node positions of a
:class:`benchctl.campaign.yaml_io.LoadedYaml`; :func:`load_bench` reads a bench config file.
"""

from __future__ import annotations

import types
import typing
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from benchctl.bench.config import BenchConfig
from benchctl.campaign.yaml_io import (
    BUILTIN_TAGS,
    Issue,
    LoadedYaml,
    Loc,
    M,
    load_yaml,
    one_line,
    short_text,
)
from benchctl.errors import ConfigError

# --------------------------------------------------------------------------- messages


def field_path(loc: Sequence[int | str]) -> str:
    """Render a loc tuple as ``a.b[1].c``."""
    out = ""
    for item in loc:
        if isinstance(item, int):
            out += f"[{item}]"
        else:
            out += ("." if out else "") + str(item)
    return out or "(top level)"


def _is_tag(item: int | str) -> bool:
    if not isinstance(item, str):
        return False
    return "[" in item or item in BUILTIN_TAGS or item[:1].isupper() or "-" in item


def _clean_loc(loaded: LoadedYaml, loc: Loc) -> Loc:
    """Drop pydantic's union/validator tags from a loc (items that match no node)."""
    _, _, matched = loaded.walk(loc)
    return tuple(it for it, ok in zip(loc, matched, strict=True) if ok or not _is_tag(it))


def _fields_at(model: type[BaseModel], loc: Loc) -> list[str] | None:
    """Field names of the model that ``loc`` leads to from ``model`` (None: not a model)."""
    tp: Any = model
    for item in loc:
        tp = _unwrap(tp)
        if isinstance(tp, type) and issubclass(tp, BaseModel):
            if not isinstance(item, str) or item not in tp.model_fields:
                return None
            tp = tp.model_fields[item].annotation
        elif isinstance(item, int):
            args = typing.get_args(tp)
            tp = args[0] if args else Any
        else:
            return None
    tp = _unwrap(tp)
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return list(tp.model_fields)
    return None


def _unwrap(tp: Any) -> Any:
    """Strip Annotated/Optional; pick the model (or list) member of a union."""
    while True:
        origin = typing.get_origin(tp)
        if origin is typing.Annotated:
            tp = typing.get_args(tp)[0]
        elif origin in (typing.Union, types.UnionType):
            members = [a for a in typing.get_args(tp) if a is not type(None)]
            models = [a for a in members if isinstance(a, type) and issubclass(a, BaseModel)]
            tp = models[0] if models else members[0]
        else:
            return tp


def _message(model: type[BaseModel], err: dict[str, Any], loc: Loc) -> str:
    etype = err["type"]
    path = field_path(loc)
    value = err.get("input")
    msg = one_line(err.get("msg", "invalid"))
    ctx = err.get("ctx") or {}
    if etype == "extra_forbidden":
        allowed = _fields_at(model, loc[:-1])
        hint = f" (allowed: {', '.join(allowed)})" if allowed else ""
        return f"{path}: unknown key{hint}"
    if etype == "missing":
        return f"{path}: required field missing"
    if etype == "value_error":
        text = msg.removeprefix("Value error, ")
        return f"{path}: {text}"
    if etype in ("literal_error", "enum"):
        return f"{path}: {short_text(value)} is not allowed (allowed: {ctx.get('expected', '?')})"
    if etype == "assertion_error":
        return f"{path}: {msg.removeprefix('Assertion failed, ')}"
    if etype.startswith(("model_type", "model_attributes_type", "dict_type")):
        return f"{path}: {short_text(value)} given, expected a mapping"
    if etype == "list_type":
        return f"{path}: {short_text(value)} given, expected a list"
    if etype == "union_tag_invalid" or etype == "union_tag_not_found":
        return f"{path}: {short_text(value)}: {msg}"
    text = msg[:1].lower() + msg[1:]
    return f"{path}: {short_text(value)}: {text}"


_NOT_TEXT = "is not text (keys are names)"


def validate_model(
    model: type[M],
    loaded: LoadedYaml,
    *,
    data: Any = None,
    checks: Callable[[M], Iterable[Issue]] | None = None,
    context: dict[str, Any] | None = None,
) -> M:
    """Validate ``loaded.data`` (or ``data``) into ``model``; raise one located ConfigError.

    The error lists every problem found, one ``file:line:col: field: problem`` line each, in
    document order (missing keys last: a missing key is often a misspelt one, reported first
    as unknown). ``checks`` runs after a successful pydantic pass and may yield
    :class:`Issue` (semantic, cross-field problems); all of them are listed the same way.
    """
    payload = loaded.data if data is None else data
    try:
        obj = model.model_validate(payload, context=context)
    except ValidationError as exc:
        found: dict[str, tuple[bool, tuple[int, int]]] = {}
        for err in exc.errors(include_url=False):
            raw_loc = tuple(err["loc"])
            if raw_loc and raw_loc[-1] == "[key]":  # a mapping key of the wrong type
                loc = _clean_loc(loaded, raw_loc[:-2])
                pos = loaded.locate((*loc, raw_loc[-2]), key=True)
                text = (f"{field_path(loc)}: {one_line(err['msg']).removeprefix('Value error, ')}"
                        if err["type"] == "value_error" else
                        f"{field_path(loc)}: key {short_text(err.get('input'))} {_NOT_TEXT}")
            elif err["type"] == "invalid_key" and raw_loc:
                loc = _clean_loc(loaded, raw_loc)
                pos = loaded.locate(loc, key=True)
                text = f"{field_path(loc[:-1])}: key {short_text(err.get('input'))} {_NOT_TEXT}"
            else:
                loc = _clean_loc(loaded, raw_loc)
                pos = loaded.locate(loc, key=err["type"] == "extra_forbidden")
                text = _message(model, dict(err), loc)
            # a missing key is often a misspelt one: report the unknown/wrong key first
            rank = (err["type"] == "missing", pos)
            line_text = f"{loaded.name}:{pos[0]}:{pos[1]}: {text}"
            found[line_text] = min(rank, found.get(line_text, rank))
        raise ConfigError("\n".join(sorted(found, key=found.__getitem__))) from None
    except RecursionError:
        raise ConfigError(f"{loaded.name}:1:1: input nested too deeply") from None
    if checks is not None:
        lines = [f"{loaded.where(i.loc, key=i.key)}: {field_path(i.loc)}: {i.message}"
                 for i in checks(obj)]
        if lines:
            raise ConfigError("\n".join(dict.fromkeys(lines)))
    return obj


def bench_from_loaded(loaded: LoadedYaml) -> BenchConfig:
    """Validate a loaded bench-config file (source set to its path), its port URL included
    (:func:`check_port_url`)."""
    bench = validate_model(BenchConfig, loaded)
    bench = bench.model_copy(update={"source": str(loaded.path)})
    check_port_url(bench, loaded, ())
    return bench


def check_port_url(bench: BenchConfig, loaded: LoadedYaml, at: Loc) -> None:
    """A located ConfigError when the port URL's handler refuses it (e.g. a ``sim://`` fault
    out of bounds, a parameter given twice); *at*: where the bench mapping is in *loaded*."""
    from benchctl.bench.transport import url_problem

    if bench.port.labgrid is not None:
        return
    problem = url_problem(bench.resolved_url())
    if problem is not None:
        loc = (*at, "port", "url")
        raise ConfigError(f"{loaded.where(loc)}: {field_path(loc)}: {problem}")


def load_bench(path: Path | str) -> BenchConfig:
    """Load and validate a bench config (``configs/*.yaml``); ``.source`` is set to ``path``."""
    return bench_from_loaded(load_yaml(Path(path), what="a bench-config mapping"))
