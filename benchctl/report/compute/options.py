"""Command-line refinements of a report: ``--set`` / ``--filter`` analysis overrides and run
selection.

``--set key=value`` (repeatable) replaces one analysis setting; the value is read as a YAML
scalar or flow list (``nperseg=65536``, ``tau_grid=dense``, ``density_band_hz=[1, 40]``) and the
whole set is validated by :class:`benchctl.analysis.AnalysisSettings`.

``--filter NAME[:k=v,...]`` (repeatable) adds one noise-reduction filter
(:func:`benchctl.analysis.filters.parse_filter_arg`) *after* the campaign's own
``analysis.filters`` (and after ``--set filters=…``): ``--set filters=[]`` first drops the
campaign's, so ``--set filters=[] --filter lms`` replaces them.

Run selection: ``--only 3,5,7-9`` keeps those run indices; ``-k EXPR`` (repeatable, all must
match) keeps runs whose settings match: ``key=value`` compares one setting (numbers as numbers),
any other text is a substring of the run id or of any ``key=value`` of its settings.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import yaml
from pydantic import ValidationError

from benchctl.analysis import AnalysisSettings
from benchctl.analysis.filters import parse_filter_arg
from benchctl.analysis.filters.spec import field_allowed
from benchctl.errors import ConfigError


def _yaml_value(text: str) -> Any:
    try:
        return yaml.safe_load(text) if text.strip() else None
    except yaml.YAMLError:
        return text


def parse_sets(items: Sequence[str]) -> dict[str, Any]:
    """``["key=value", …]`` -> {key: YAML value}; ConfigError for an item without ``=``."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--set {item}: expected key=value (allowed keys: "
                              f"{', '.join(AnalysisSettings.model_fields)})")
        out[key] = _yaml_value(raw)
    return out


def _allowed(key: str) -> str:
    """Type, bounds and description of an analysis setting (for error messages)."""
    return field_allowed(AnalysisSettings, key)


def apply_sets(settings: AnalysisSettings, sets: dict[str, Any]) -> AnalysisSettings:
    """``settings`` with the ``--set`` values; ConfigError (one line, exit 2) naming the key
    and what is allowed."""
    if not sets:
        return settings
    for key in sets:
        if key not in AnalysisSettings.model_fields:
            raise ConfigError(f"--set {key}: unknown analysis setting (allowed: "
                              f"{', '.join(AnalysisSettings.model_fields)})")
    data = settings.model_dump(mode="json")
    data.update(sets)
    try:
        return AnalysisSettings.model_validate(data)
    except ValidationError as exc:
        err = exc.errors(include_url=False)[0]
        key = str(err["loc"][0]) if err["loc"] else next(iter(sets))
        msg = " ".join(str(err.get("msg", "invalid")).split())
        shown = sets.get(key, err.get("input"))
        allowed = _allowed(key) if key in AnalysisSettings.model_fields else "see docs/report.md"
        raise ConfigError(f"--set {key}={shown!r}: {msg} (allowed: {allowed})") from None


def parse_filters(items: Sequence[str]) -> tuple[Any, ...]:
    """``--filter`` values -> filter spec models; ConfigError (one line, exit 2) naming the
    option, the filter and what is allowed."""
    out = []
    for item in items:
        try:
            out.append(parse_filter_arg(item))
        except ValueError as exc:
            raise ConfigError(f"--filter {str(exc).removeprefix('filter ')}") from None
    return tuple(out)


def apply_overrides(settings: AnalysisSettings, sets: dict[str, Any],
                    filters: Sequence[Any] = ()) -> AnalysisSettings:
    """``settings`` with the ``--set`` values (:func:`apply_sets`), then the ``--filter``
    specs appended to its ``filters``."""
    out = apply_sets(settings, sets)
    if not filters:
        return out
    return out.model_copy(update={"filters": (*out.filters, *filters)})


@dataclass(frozen=True)
class Selection:
    """Which runs a report covers: indices (``--only``) and expressions (``-k``)."""

    only: frozenset[int] | None = None
    only_text: str | None = None
    exprs: tuple[str, ...] = field(default_factory=tuple)

    @property
    def active(self) -> bool:
        return self.only is not None or bool(self.exprs)

    def describe(self) -> str:
        """``--only 3,5 -k usart_baud=104000`` style text (empty when inactive)."""
        bits = [f"--only {self.only_text}"] if self.only_text else []
        bits += [f"-k {e}" for e in self.exprs]
        return " ".join(bits)

    def to_json(self) -> dict[str, Any] | None:
        if not self.active:
            return None
        return {"only": sorted(self.only) if self.only is not None else None,
                "k": list(self.exprs), "text": self.describe()}

    def matches(self, index: int, run_id: str, settings: dict[str, Any]) -> bool:
        if self.only is not None and index not in self.only:
            return False
        return all(_match(e, run_id, settings) for e in self.exprs)


def parse_only(text: str) -> frozenset[int]:
    """``3,5,7-9`` -> {3, 5, 7, 8, 9}; ConfigError for anything else."""
    out: set[int] = set()
    for part in text.split(","):
        part = part.strip()
        lo, dash, hi = part.partition("-")
        try:
            a = int(lo)
            b = int(hi) if dash else a
        except ValueError:
            raise ConfigError(f"--only {text}: {part!r} is not allowed (allowed: run indices "
                              "and ranges, e.g. 3,5,7-9)") from None
        if a < 0 or b < a:
            raise ConfigError(f"--only {text}: {part!r} is not allowed (allowed: indices ≥ 0, "
                              "ranges low-high)")
        out.update(range(a, b + 1))
    return frozenset(out)


def make_selection(only: str | None, exprs: Sequence[str] | None) -> Selection:
    """The selection of ``--only`` / ``-k`` (inactive when neither is given)."""
    return Selection(only=parse_only(only) if only else None, only_text=only or None,
                     exprs=tuple(exprs or ()))


def _same(value: Any, text: str) -> bool:
    want = _yaml_value(text)
    if isinstance(value, bool) or isinstance(want, bool):
        return value == want or str(value).lower() == text.lower()
    if isinstance(value, int | float) and isinstance(want, int | float):
        return float(value) == float(want)
    return str(value) == text


def _match(expr: str, run_id: str, settings: dict[str, Any]) -> bool:
    key, sep, text = expr.partition("=")
    if sep and key.strip() in settings:
        return _same(settings[key.strip()], text.strip())
    if sep:
        return False
    return expr in run_id or any(expr in f"{k}={v}" for k, v in settings.items())
