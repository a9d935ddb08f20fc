"""Campaign files (``campaigns/*.yaml``): the pydantic models of a campaign.

A campaign names a bench, a sweep over acquisition settings, how much to capture per run and
(opaque here) analysis options, pass/fail limits and expected values. Expansion into runs:
:mod:`benchctl.campaign.expand`; loading and checking a file: :mod:`benchctl.campaign.load`.

Units: ODR in Hz (nominal), SPI clock in Hz (requested), USART baud in bit/s (requested),
range in g, times in s.
"""

from __future__ import annotations

import math
import re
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

from benchctl.bench import adxl346
from benchctl.bench.config import BenchConfig
from benchctl.campaign.metadata import MetadataKey, MetadataValue
from benchctl.campaign.spec import CaptureSpec

#: Sweep axes in expansion order (first = slowest-varying in grid order).
AXES: tuple[str, ...] = (
    "odr_hz", "spi_hz", "usart_baud", "axis", "range_g", "full_res", "read_mode", "pacing",
    "frame_format",
)
NUMERIC_AXES = ("odr_hz", "spi_hz", "usart_baud")
AxisName = Literal[
    "odr_hz", "spi_hz", "usart_baud", "axis", "range_g", "full_res", "read_mode", "pacing",
    "frame_format",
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
            f"{num_text(value)} is not an ADXL346 output data rate (allowed: {_ODR_ALLOWED})"
        ) from None
    return float(adxl346.ODR_TEXT[code])


def num_text(value: float) -> str:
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
                    f"step {num_text(self.step)} moves away from stop {num_text(self.stop)} "
                    f"(start {num_text(self.start)})"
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
FrameFormatValue = Literal["paper", "checked"]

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
    frame_format: _choice_axis(  # type: ignore[valid-type]
        FrameFormatValue, "stream frame: paper (0xCC, DATAx0, DATAx1; 3 bytes, no check) or "
        "checked (0xCC, SEQ, DATAx0, DATAx1, CRC-8; 5 bytes)"
    ) = ["paper"]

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
    frame_format: Annotated[list[FrameFormatValue], BeforeValidator(_listify)] | None = None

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
            raise ValueError(f"min {num_text(self.min)} is above max {num_text(self.max)}")
        return self


def _selector(item: Any) -> Any:
    return Annotated[list[item], BeforeValidator(_listify)] | None  # type: ignore[valid-type]


class Expectation(_Strict):
    """An expected value of a report metric (``expect:``, judged by ``benchctl report --check``).

    Applies to every analysed run whose settings match all selector keys given (each a value or
    a list; none: every run). ``value`` and ``tolerance`` are in the metric's unit,
    ``tolerance_pct`` in % of ``value``; with both, the larger allowance applies.
    """

    metric: str = Field(min_length=1, description="metric name, interpreted by the report")
    value: float = Field(description="expected value, in the metric's unit")
    tolerance: float | None = Field(None, ge=0, description="allowed |measured - value|, "
                                    "in the metric's unit")
    tolerance_pct: float | None = Field(None, ge=0, description="allowed |measured - value|, "
                                        "in % of value")
    odr_hz: _selector(OdrValue) = None  # type: ignore[valid-type]
    spi_hz: _selector(SpiValue) = None  # type: ignore[valid-type]
    usart_baud: _selector(BaudValue) = None  # type: ignore[valid-type]
    axis: _selector(AxisValue) = None  # type: ignore[valid-type]
    range_g: _selector(RangeValue) = None  # type: ignore[valid-type]
    full_res: _selector(bool) = None  # type: ignore[valid-type]
    read_mode: _selector(ReadModeValue) = None  # type: ignore[valid-type]
    pacing: _selector(PacingValue) = None  # type: ignore[valid-type]
    frame_format: _selector(FrameFormatValue) = None  # type: ignore[valid-type]

    @model_validator(mode="after")
    def _tolerance(self) -> Expectation:
        if self.tolerance is None and self.tolerance_pct is None:
            raise ValueError("an expectation needs tolerance (metric's unit), tolerance_pct "
                             "(%) or both")
        return self

    def selectors(self) -> dict[str, list[Any]]:
        """The settings this expectation is restricted to, with their values."""
        return {a: getattr(self, a) for a in AXES if getattr(self, a) is not None}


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
    if not NAME_PATTERN.fullmatch(name):  # fullmatch: 'abc\n' is refused too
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
    expect: list[Expectation] = Field(
        default_factory=list, description="expected metric values (per matching setting)"
    )
    metadata: dict[MetadataKey, MetadataValue] = Field(
        default_factory=dict, description="the experiment's metadata (operator, device under "
        "test, temperature, a note …): key -> text or number, stored in every run file"
    )
