"""Campaign files (``campaigns/*.yaml``): models, loading and the pure run expansion.

A campaign names a bench, a sweep over acquisition settings, how much to capture per run and
(opaque here) analysis options and pass/fail limits. :func:`expand` turns it into the ordered
list of :class:`benchctl.spec.RunSpec`; it is pure and deterministic.

Expansion order (``order: grid``): the cartesian product over the axes in :data:`AXES` order,
the first axis varying slowest; a ``zip`` group varies as one axis at the position of its
first member; ``exclude`` rules then drop runs; repeats are innermost (run, repeat 0..n-1).
``order: random`` is a permutation of that list by ``random.Random(seed).shuffle``.

``run_id`` = first 16 hex digits of sha256 over the canonical JSON (sorted keys, no spaces)
of ``{"campaign": name, "settings": {8 axes + capture duration_s/frames/settle_s},
"repeat": r}``; it does not depend on the order, so resumes and reruns match runs.

Units: ODR in Hz (nominal), SPI clock in Hz (requested), USART baud in bit/s (requested),
range in g, times in s.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import random
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    model_validator,
)

from benchctl import adxl346, timing
from benchctl.bench import DEFAULT_BENCH, BenchConfig
from benchctl.config_io import (
    Issue,
    LoadedYaml,
    field_path,
    load_bench,
    load_yaml,
    validate_model,
)
from benchctl.errors import ConfigError
from benchctl.spec import CaptureSpec, RunSpec

#: Sweep axes in expansion order (first = slowest-varying in grid order).
AXES: tuple[str, ...] = (
    "odr_hz", "spi_hz", "usart_baud", "axis", "range_g", "full_res", "read_mode", "pacing",
)
NUMERIC_AXES = ("odr_hz", "spi_hz", "usart_baud")
AxisName = Literal[
    "odr_hz", "spi_hz", "usart_baud", "axis", "range_g", "full_res", "read_mode", "pacing"
]
#: Largest number of values one axis range may generate.
MAX_AXIS_VALUES = 10_000
#: Largest number of runs a campaign may expand to (before exclusion, repeats included).
MAX_RUNS = 100_000
MAX_REPEATS = 10_000

_ODR_ALLOWED = ", ".join(adxl346.ODR_TEXT[c] for c in range(16))


class CampaignError(ValueError):
    """A campaign that cannot be expanded; ``loc`` is the field path of the problem."""

    def __init__(self, loc: tuple[int | str, ...], message: str) -> None:
        super().__init__(message)
        self.loc = loc
        self.message = message


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


# ------------------------------------------------------------------------ axis values


def canonical_odr(value: float) -> float:
    """The datasheet value (Hz) of an ADXL346 ODR (3.125 -> 3.13); ValueError otherwise."""
    try:
        code = adxl346.rate_code(value)
    except ValueError:
        raise ValueError(
            f"{_num(value)} is not an ADXL346 output data rate (allowed: {_ODR_ALLOWED})"
        ) from None
    return float(adxl346.ODR_TEXT[code])


def _num(value: float) -> str:
    return f"{value:.12g}" if isinstance(value, float) else str(value)


def _listify(value: Any) -> Any:
    return value if isinstance(value, list) else [value]


def _values_or_range(value: Any) -> str:
    return "range" if isinstance(value, dict) else "values"


class Range(_Strict):
    """An inclusive numeric range: ``{start, stop, step}`` or ``{start, stop, num}``.

    ``step`` values run from ``start`` while within half a step of ``stop``; ``num`` gives
    that many evenly spaced values including both ends.
    """

    start: float = Field(description="first value (unit of the axis)")
    stop: float = Field(description="last value (inclusive, within half a step)")
    step: float | None = Field(None, description="increment (unit of the axis); sign toward stop")
    num: int | None = Field(None, ge=1, le=MAX_AXIS_VALUES, description="number of values")

    @model_validator(mode="after")
    def _check(self) -> Range:
        if (self.step is None) == (self.num is None):
            raise ValueError("give exactly one of step or num")
        if self.step is not None:
            if self.step == 0:
                raise ValueError("step must not be 0")
            span = (self.stop - self.start) / self.step
            if span < -0.5:
                raise ValueError(
                    f"step {_num(self.step)} moves away from stop {_num(self.stop)} "
                    f"(start {_num(self.start)})"
                )
            if not math.isfinite(span) or span + 1 > MAX_AXIS_VALUES:
                raise ValueError(f"range yields more than {MAX_AXIS_VALUES} values")
        return self

    def values(self) -> list[float]:
        """The generated values, rounded to 12 significant digits."""
        if self.step is not None:
            n = math.floor((self.stop - self.start) / self.step + 0.5) + 1
            raw = [self.start + i * self.step for i in range(max(n, 0))]
        else:
            num = self.num or 1
            span = self.stop - self.start
            raw = [self.start + span * i / (num - 1) for i in range(num)] if num > 1 else [
                self.start
            ]
        return [float(f"{v:.12g}") for v in raw]


def _numeric_axis(item: Any, description: str) -> Any:
    listed = Annotated[
        list[item],  # type: ignore[valid-type]
        Field(min_length=1, max_length=MAX_AXIS_VALUES),
        BeforeValidator(_listify, json_schema_input_type=item | list[item]),  # type: ignore[operator]
    ]
    return Annotated[
        Annotated[listed, Tag("values")] | Annotated[Range, Tag("range")],
        Discriminator(_values_or_range),
        Field(description=description),
    ]


def _choice_axis(item: Any, description: str) -> Any:
    return Annotated[
        list[item],  # type: ignore[valid-type]
        Field(min_length=1, description=description),
        BeforeValidator(_listify, json_schema_input_type=item | list[item]),  # type: ignore[operator]
    ]


OdrValue = Annotated[float, AfterValidator(canonical_odr)]
SpiValue = Annotated[float, Field(gt=0, le=1e9)]
BaudValue = Annotated[int, Field(gt=0, le=100_000_000)]
AxisValue = Literal["x", "y", "z"]
RangeValue = Literal[2, 4, 8, 16]
ReadModeValue = Literal["pair", "burst"]
PacingValue = Literal["tc", "b2b"]

OdrAxis = _numeric_axis(
    OdrValue, "nominal ADXL346 output data rate, Hz (0.10, 0.20, …, 1600, 3200)"
)
SpiAxis = _numeric_axis(
    SpiValue, "requested SPI clock, Hz (firmware uses the fastest 72 MHz/2^k <= min(this, 5 MHz))"
)
BaudAxis = _numeric_axis(BaudValue, "requested USART baud, bit/s (achieved = 72 MHz / BRR)")


class Sweep(_Strict):
    """The acquisition settings to sweep; each axis is a value, a list or (numeric) a range."""

    odr_hz: OdrAxis
    spi_hz: SpiAxis = [2_250_000.0]
    usart_baud: BaudAxis
    axis: _choice_axis(AxisValue, "sensor axis streamed: x, y or z")  # type: ignore[valid-type]
    range_g: _choice_axis(RangeValue, "measurement range, g: 2, 4, 8 or 16") = [2]  # type: ignore[valid-type]
    full_res: _choice_axis(bool, "full-resolution mode (256 LSB/g at every range)") = [True]  # type: ignore[valid-type]
    read_mode: _choice_axis(  # type: ignore[valid-type]
        ReadModeValue, "pair: two single-byte SPI reads (low, high); burst: one 2-byte read"
    ) = ["pair"]
    pacing: _choice_axis(  # type: ignore[valid-type]
        PacingValue, "tc: wait for transmission complete per byte; b2b: back-to-back bytes"
    ) = ["tc"]

    def raw_values(self, axis: str) -> list[Any]:
        """The listed values of ``axis`` (a range is expanded; no per-value checks)."""
        value = getattr(self, axis)
        return value.values() if isinstance(value, Range) else list(value)


class ExcludeRule(_Strict):
    """Drop every run whose settings match all keys given (each a value or a list)."""

    odr_hz: Annotated[list[OdrValue], BeforeValidator(_listify)] | None = None
    spi_hz: Annotated[list[SpiValue], BeforeValidator(_listify)] | None = None
    usart_baud: Annotated[list[BaudValue], BeforeValidator(_listify)] | None = None
    axis: Annotated[list[AxisValue], BeforeValidator(_listify)] | None = None
    range_g: Annotated[list[RangeValue], BeforeValidator(_listify)] | None = None
    full_res: Annotated[list[bool], BeforeValidator(_listify)] | None = None
    read_mode: Annotated[list[ReadModeValue], BeforeValidator(_listify)] | None = None
    pacing: Annotated[list[PacingValue], BeforeValidator(_listify)] | None = None

    @model_validator(mode="after")
    def _not_empty(self) -> ExcludeRule:
        if not self.keys():
            raise ValueError(f"an exclude rule needs at least one axis ({', '.join(AXES)})")
        return self

    def keys(self) -> dict[str, list[Any]]:
        """The axes this rule constrains, with their values."""
        return {a: getattr(self, a) for a in AXES if getattr(self, a) is not None}

    def matches(self, settings: dict[str, Any]) -> bool:
        """True when every key of the rule matches the run's setting."""
        return all(settings[a] in vals for a, vals in self.keys().items())


class CaptureSection(CaptureSpec):
    """How much to record per run: exactly one of ``duration_s`` / ``frames``."""

    model_config = ConfigDict(strict=True, allow_inf_nan=False)

    @model_validator(mode="after")
    def _exactly_one(self) -> CaptureSection:
        if (self.duration_s is None) == (self.frames is None):
            raise ValueError("give exactly one of duration_s (s) or frames")
        return self

    def spec(self) -> CaptureSpec:
        """As the plain :class:`CaptureSpec` the run carries."""
        return CaptureSpec(**self.model_dump())


class Limit(_Strict):
    """A pass/fail limit for ``benchctl report --check`` (metric names: see docs/report.md).

    ``max``/``min`` are in the metric's unit (e.g. µg/√Hz for ``noise_density``, Hz for
    ``update_rate``).
    """

    metric: str = Field(min_length=1, description="metric name, interpreted by the report")
    axis: AxisValue | None = Field(None, description="sensor axis the limit applies to")
    max: float | None = Field(None, description="upper limit, in the metric's unit")
    min: float | None = Field(None, description="lower limit, in the metric's unit")

    @model_validator(mode="after")
    def _bounds(self) -> Limit:
        if self.max is None and self.min is None:
            raise ValueError("a limit needs max, min or both")
        if self.max is not None and self.min is not None and self.min > self.max:
            raise ValueError(f"min {_num(self.min)} is above max {_num(self.max)}")
        return self


BenchRef = Annotated[
    Annotated[str, Tag("path"), Field(min_length=1)] | Annotated[BenchConfig, Tag("inline")],
    Discriminator(
        lambda v: "path" if isinstance(v, str) else "inline" if isinstance(v, dict | BenchConfig)
        else None,
        custom_error_type="bench_ref",
        custom_error_message="expected a path to a bench config (text) or an inline bench mapping",
    ),
]


NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$")


def _check_name(name: str) -> str:
    if not NAME_PATTERN.match(name):
        raise ValueError(
            f"{name[:70]!r} is not a valid campaign name (allowed: letters, digits, '.', '_', "
            "'-'; 1-64 characters, starting with a letter or digit)"
        )
    return name


class Campaign(_Strict):
    """A campaign file: what to measure, on which bench, how much, and how to judge it."""

    name: Annotated[str, AfterValidator(_check_name)] = Field(
        json_schema_extra={"pattern": NAME_PATTERN.pattern},
        description="campaign name (letters, digits, . _ -; used in output paths and run ids)",
    )
    description: str = Field("", description="free text")
    bench: BenchRef | None = Field(
        None,
        description="bench config: path relative to this file, or an inline mapping; "
        "default: the built-in simulator bench",
    )
    output: str = Field("results", min_length=1, description="output root directory")
    sweep: Sweep
    zip: list[Annotated[list[AxisName], Field(min_length=2)]] = Field(
        default_factory=list, description="groups of axes that vary together (equal lengths)"
    )
    exclude: list[ExcludeRule] = Field(
        default_factory=list, description="rules: drop runs matching every key of a rule"
    )
    repeats: int = Field(1, ge=1, le=MAX_REPEATS, description="runs per setting (innermost)")
    order: Literal["grid", "random"] = Field("grid", description="run order")
    seed: int = Field(0, description="seed of the random order")
    capture: CaptureSection
    analysis: dict[str, Any] = Field(
        default_factory=dict, description="analysis options (see docs/analysis.md); preserved"
    )
    limits: list[Limit] = Field(default_factory=list, description="pass/fail limits")


# ------------------------------------------------------------------------ expansion


def _axis_values(c: Campaign) -> tuple[dict[str, list[Any]], list[Issue]]:
    """Per-axis value lists (ranges expanded, checked) and the issues found."""
    issues: list[Issue] = []
    values: dict[str, list[Any]] = {}
    for axis in AXES:
        raw = getattr(c.sweep, axis)
        vals = c.sweep.raw_values(axis)
        if isinstance(raw, Range):
            checked: list[Any] = []
            for v in vals:
                try:
                    if axis == "odr_hz":
                        v = canonical_odr(v)
                    elif axis == "usart_baud":
                        if v != int(v):
                            raise ValueError(f"range value {_num(v)} is not a whole baud")
                        v = int(v)
                    if v <= 0:
                        raise ValueError(f"range value {_num(v)} must be > 0")
                except ValueError as exc:
                    issues.append(Issue(("sweep", axis), str(exc)))
                    break
                checked.append(v)
            vals = checked
        values[axis] = vals
    return values, issues


def structure_issues(c: Campaign) -> list[Issue]:
    """Cross-field problems of a campaign (zip, duplicates, size), in field order."""
    values, issues = _axis_values(c)
    if issues:
        return issues
    zipped: dict[str, tuple[int, int]] = {}
    for g, group in enumerate(c.zip):
        for k, axis in enumerate(group):
            if axis in zipped:
                where = zipped[axis]
                issues.append(
                    Issue(("zip", g, k), f"{axis} is already in zip[{where[0]}] (an axis can "
                          "be in one zip group only)")
                )
                return issues
            zipped[axis] = (g, k)
        lengths = [len(values[a]) for a in group]
        if len(set(lengths)) > 1:
            desc = ", ".join(
                f"{a} has {n} value{'s' * (n != 1)}" for a, n in zip(group, lengths, strict=True)
            )
            issues.append(Issue(("zip", g), f"zipped axes must have equal lengths: {desc}"))
            return issues
        seen: dict[tuple[Any, ...], int] = {}
        for i, combo in enumerate(zip(*(values[a] for a in group), strict=True)):
            if combo in seen:
                issues.append(
                    Issue(("zip", g), f"zipped values {combo} repeat at positions {seen[combo]} "
                          f"and {i} (use repeats: to measure a setting more than once)")
                )
                return issues
            seen[combo] = i
    for axis in AXES:
        if axis in zipped:
            continue
        seen_v: dict[Any, int] = {}
        for j, v in enumerate(values[axis]):
            if v in seen_v:
                loc: tuple[int | str, ...] = ("sweep", axis)
                if isinstance(getattr(c.sweep, axis), list):
                    loc = (*loc, j)
                issues.append(
                    Issue(loc, f"duplicate value {_show(v)} (same as [{seen_v[v]}]); use "
                          "repeats: to measure a setting more than once")
                )
                return issues
            seen_v[v] = j
    size = c.repeats
    for factor in _factor_lengths(c, values):
        size *= factor
    if size > MAX_RUNS:
        issues.append(Issue(("sweep",), f"expands to {size} runs (max {MAX_RUNS})", key=True))
    return issues


def _show(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return _num(v) if isinstance(v, int | float) else str(v)


def _factor_lengths(c: Campaign, values: dict[str, list[Any]]) -> Iterator[int]:
    for members in _factors(c):
        yield len(values[members[0]])


def _factors(c: Campaign) -> list[tuple[str, ...]]:
    """The product's factors in order: single axes, or zip groups at their first member."""
    group_of = {a: tuple(g) for g in c.zip for a in g}
    out: list[tuple[str, ...]] = []
    for axis in AXES:
        group = group_of.get(axis, (axis,))
        if group not in out:
            out.append(group)
    return out


def run_id(campaign_name: str, settings: dict[str, Any], repeat: int) -> str:
    """Stable id of a run: sha256 of canonical JSON {campaign, settings, repeat}, 16 hex."""
    doc = {"campaign": campaign_name, "settings": settings, "repeat": repeat}
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def expand(campaign: Campaign) -> list[RunSpec]:
    """All runs of a campaign in run order (see the module doc). Pure.

    Raises CampaignError for zip length mismatches, duplicate settings, too many runs or
    an expansion that yields no runs.
    """
    issues = structure_issues(campaign)
    if issues:
        raise CampaignError(issues[0].loc, issues[0].message)
    values, _ = _axis_values(campaign)
    factor_rows: list[list[dict[str, Any]]] = []
    for members in _factors(campaign):
        columns = zip(*(values[a] for a in members), strict=True)
        rows = [dict(zip(members, combo, strict=True)) for combo in columns]
        factor_rows.append(rows)
    capture = campaign.capture.spec()
    capture_id = capture.model_dump(include={"duration_s", "frames", "settle_s"})
    settings_list: list[tuple[dict[str, Any], int]] = []
    for parts in itertools.product(*factor_rows):
        settings: dict[str, Any] = {}
        for part in parts:
            settings.update(part)
        settings = {a: settings[a] for a in AXES}
        if any(rule.matches(settings) for rule in campaign.exclude):
            continue
        settings_list.extend((settings, r) for r in range(campaign.repeats))
    if not settings_list:
        raise CampaignError(("exclude",), "every run is excluded: the campaign has 0 runs")
    if campaign.order == "random":
        random.Random(campaign.seed).shuffle(settings_list)
    runs: list[RunSpec] = []
    for index, (settings, repeat) in enumerate(settings_list):
        rid = run_id(campaign.name, {**settings, "capture": capture_id}, repeat)
        runs.append(
            RunSpec(
                run_id=rid, campaign=campaign.name, index=index, repeat=repeat,
                capture=capture, **settings,
            )
        )
    return runs


def _campaign_checks(c: Campaign) -> list[Issue]:
    issues = structure_issues(c)
    if issues:
        return issues
    try:
        expand(c)
    except CampaignError as exc:
        return [Issue(exc.loc, exc.message, key=exc.loc == ("exclude",))]
    return []


# ------------------------------------------------------------------------ loading


@dataclass
class LoadedCampaign:
    """A validated campaign file: the model, its text and hash and its node positions."""

    path: Path
    campaign: Campaign
    text: str
    sha256: str
    yaml: LoadedYaml


def load_campaign(path: Path | str) -> LoadedCampaign:
    """Read, parse and validate a campaign file; ConfigError (file:line:col: …) otherwise."""
    loaded = load_yaml(Path(path), what="a campaign mapping")
    campaign = validate_model(Campaign, loaded, checks=_campaign_checks)
    return LoadedCampaign(loaded.path, campaign, loaded.text, loaded.sha256, loaded)


def resolve_bench(loaded: LoadedCampaign, override: Path | str | None = None) -> BenchConfig:
    """The bench of a campaign: ``override`` if given, else the file (relative to the
    campaign file) or inline mapping named by ``bench:``, else the default simulator bench.
    """
    if override is not None:
        return load_bench(Path(override))
    ref = loaded.campaign.bench
    if ref is None:
        return DEFAULT_BENCH
    if isinstance(ref, BenchConfig):
        return ref.model_copy(update={"source": str(loaded.path)})
    target = Path(os.path.normpath(loaded.path.parent / ref))
    if not target.is_file():
        problem = "is a directory" if target.is_dir() else "file not found"
        raise ConfigError(
            f"{loaded.yaml.where(('bench',))}: bench: {ref!r}: {problem} "
            f"(relative to the campaign file: {target})"
        )
    return load_bench(target)


def bench_issues(campaign: Campaign, bench: BenchConfig) -> list[Issue]:
    """Sweep values the bench cannot produce (baud outside BRR range, SPI below /256)."""
    mcu = bench.profile.mcu
    issues: list[Issue] = []
    for axis, check in (
        ("usart_baud", lambda v: timing.usart_brr(v, mcu.usart_clock_hz)),
        ("spi_hz", lambda v: timing.spi_divider(v, mcu.spi_clock_source_hz)),
    ):
        raw = getattr(campaign.sweep, axis)
        for j, v in enumerate(campaign.sweep.raw_values(axis)):
            try:
                check(v)
            except (ValueError, OverflowError) as exc:
                loc: tuple[int | str, ...] = ("sweep", axis)
                if isinstance(raw, list):
                    loc = (*loc, j)
                issues.append(Issue(loc, f"{exc} on bench {bench.name!r}"))
                return issues
    return issues


def check_bench(loaded: LoadedCampaign, bench: BenchConfig) -> None:
    """Raise a located ConfigError when the bench cannot produce a sweep value."""
    for issue in bench_issues(loaded.campaign, bench):
        raise ConfigError(
            f"{loaded.yaml.where(issue.loc)}: {field_path(issue.loc)}: {issue.message}"
        )


@dataclass
class PreparedCampaign:
    """A campaign ready to plan or run: file, bench and expanded runs."""

    loaded: LoadedCampaign
    bench: BenchConfig
    runs: list[RunSpec]


def prepare(path: Path | str, bench_override: Path | str | None = None) -> PreparedCampaign:
    """Load a campaign, resolve and check its bench, expand its runs (ConfigError if bad)."""
    loaded = load_campaign(path)
    bench = resolve_bench(loaded, bench_override)
    check_bench(loaded, bench)
    return PreparedCampaign(loaded, bench, expand(loaded.campaign))
