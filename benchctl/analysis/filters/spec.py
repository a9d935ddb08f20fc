"""Filter specifications: one strict pydantic model per family, a discriminated union on ``name``.

A campaign lists them under ``analysis.filters:`` (YAML mappings) and the CLI takes
``--filter NAME[:k=v,...]`` (:func:`parse_filter_arg`). Every model is strict
(``extra="forbid"``, no type coercion, no NaN/inf) so a bad parameter is one pydantic error
whose ``loc`` is the field path (``filters[0].lam``) that ``benchctl validate`` turns into
``file:line:col``. Units are in the field names and descriptions. Identity settings (output ==
input) are named in each model's docstring; docs/analysis/filters.md.
"""

from __future__ import annotations

import re
import typing
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    TypeAdapter,
    ValidationError,
    field_validator,
    model_validator,
)

MAX_ORDER = 64


class _FilterBase(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)

    label: str | None = Field(
        None, min_length=1, max_length=80,
        description="name shown in the report (default: the canonical NAME:k=v form)",
    )


class RlsSpec(_FilterBase):
    """Exponentially weighted recursive-least-squares one-step predictor.

    Output ŷ[n] = w[n-1]ᵀ u[n], u[n] = [bias_g, x[n-1]-x[0], …, x[n-order]-x[0]], plus x[0]:
    the prediction of x[n] from the past only (causal, one sample ahead). Identity:
    ``order: 0`` (no predictor; the output is the input).
    """

    name: Literal["rls"]
    order: int = Field(
        8, ge=0, le=MAX_ORDER, description="predictor taps (past samples); 0 = identity"
    )
    lam: float = Field(
        0.999, gt=0.0, le=1.0,
        description="forgetting factor λ (memory ≈ 1/(1-λ) samples; 1 = growing memory)",
    )
    delta_g2: float = Field(
        1e-6, gt=0.0, description="initial inverse correlation P(0) = I/δ, δ in g²"
    )
    bias_g: float = Field(
        1e-3, ge=0.0,
        description="value of the constant regressor, g (lets the predictor track the local "
        "mean; 0 = none)",
    )


class LmsSpec(_FilterBase):
    """Normalised LMS one-step predictor (same regressor and output as :class:`RlsSpec`),
    w += μ·e·u / (ε + uᵀu). Identity: ``order: 0``."""

    name: Literal["lms"]
    order: int = Field(
        8, ge=0, le=MAX_ORDER, description="predictor taps (past samples); 0 = identity"
    )
    mu: float = Field(
        0.01, ge=0.0, lt=2.0, description="normalised step μ (dimensionless, stable for 0 < μ < 2)"
    )
    eps_g2: float = Field(1e-12, gt=0.0, description="regularisation ε of the normalisation, g²")
    bias_g: float = Field(
        1e-3, ge=0.0,
        description="value of the constant regressor, g (set it near the input's rms so the "
        "constant and the taps adapt at comparable rates; 0 = none)",
    )


class KalmanSpec(_FilterBase):
    """Kalman filter with a random-walk (nearly constant acceleration) state model:
    a[n] = a[n-1] + w, Var w = q; z[n] = a[n] + v, Var v = r. Output: the filtered estimate
    â[n|n] (causal). Give ``q_g2`` and ``r_g2``, or ``from_fit: true`` to take
    q = K²/fs and r = N²·fs from the record's own IEEE 952 fit. Identity: ``r_g2: 0``.
    """

    name: Literal["kalman"]
    model: Literal["random_walk"] = Field(
        "random_walk", description="state model (random walk = nearly constant acceleration)"
    )
    q_g2: float | None = Field(None, ge=0.0, description="process noise variance per sample, g²")
    r_g2: float | None = Field(None, ge=0.0, description="measurement noise variance, g²")
    from_fit: bool = Field(
        False, description="q = K²/fs, r = N²·fs from the record's fitted N (g/√Hz), K (g/√s)"
    )

    @model_validator(mode="after")
    def _noise(self) -> KalmanSpec:
        given = [f for f in ("q_g2", "r_g2") if getattr(self, f) is not None]
        if self.from_fit and given:
            raise ValueError(f"from_fit takes q and r from the fit: remove {', '.join(given)}")
        if not self.from_fit and len(given) < 2:
            missing = [f for f in ("q_g2", "r_g2") if f not in given]
            raise ValueError(
                f"give q_g2 and r_g2 (missing: {', '.join(missing)}) or from_fit: true"
            )
        return self


WAVELET_MODES = ("periodization", "symmetric", "reflect", "zero", "constant", "smooth",
                 "periodic", "antisymmetric", "antireflect")


class WaveletSpec(_FilterBase):
    """Wavelet thresholding (PyWavelets): decompose to ``level``, threshold every detail
    coefficient (hard or soft) at ``scale`` × the universal (VisuShrink, σ√(2 ln n)) or SURE
    threshold, with σ = MAD/0.6745 of the finest details (or of each level), reconstruct.
    Not causal (each output depends on the wavelet support around it). Identity: ``scale: 0``.
    """

    name: Literal["wavelet"]
    wavelet: str = Field(
        "db4", description="discrete wavelet name (pywt.wavelist(kind='discrete'))"
    )
    level: int | None = Field(
        6, ge=1, le=30,
        description="decomposition levels (details above fs/2^(level+1) Hz are thresholded); "
        "null = the largest level pywt allows",
    )
    mode: Literal["soft", "hard"] = Field("soft", description="thresholding rule")
    threshold: Literal["universal", "sure"] = Field(
        "universal", description="universal σ√(2 ln n) (VisuShrink) or per-level SURE"
    )
    scale: float = Field(1.0, ge=0.0, description="factor on the threshold; 0 = identity")
    sigma: Literal["finest", "per_level"] = Field(
        "finest", description="noise σ from the MAD of the finest details, or of each level"
    )
    extension: Literal[WAVELET_MODES] = Field(  # type: ignore[valid-type]
        "periodization", description="signal extension at the record ends (pywt mode)"
    )

    @field_validator("wavelet")
    @classmethod
    def _known(cls, value: str) -> str:
        import pywt

        names = pywt.wavelist(kind="discrete")
        if value not in names:
            raise ValueError(
                f"unknown wavelet {value!r} (allowed: discrete pywt wavelets such as "
                "haar, db1…db38, sym2…sym20, coif1…coif17, bior*, rbio*, dmey)"
            )
        return value


class _UnknownFilter(BaseModel):
    """Where a mapping without a known ``name`` is routed: its only check fails on ``name``
    (``filters[i].name: 'x' is not allowed (allowed: …)`` or ``required field missing``)."""

    model_config = ConfigDict(extra="ignore", strict=True)
    name: Literal["rls", "lms", "kalman", "wavelet"]


def _tag(value: Any) -> str | None:
    """Union tag of a filter mapping: its model's class name (so the tag in a pydantic
    ``loc`` never collides with a parameter name, and reads as a union tag, not a field);
    mappings without a known name go to :class:`_UnknownFilter`."""
    if not isinstance(value, dict | BaseModel):
        return None
    name = value.get("name") if isinstance(value, dict) else getattr(value, "name", None)
    model = FILTER_MODELS.get(name) if isinstance(name, str) else None
    return model.__name__ if model is not None else "UnknownFilter"


FILTER_MODELS: dict[str, type[_FilterBase]] = {
    "rls": RlsSpec, "lms": LmsSpec, "kalman": KalmanSpec, "wavelet": WaveletSpec,
}
FILTER_NAMES: tuple[str, ...] = tuple(FILTER_MODELS)
assert typing.get_args(_UnknownFilter.model_fields["name"].annotation) == FILTER_NAMES

FilterSpec = Annotated[
    Annotated[RlsSpec, Tag("RlsSpec")]
    | Annotated[LmsSpec, Tag("LmsSpec")]
    | Annotated[KalmanSpec, Tag("KalmanSpec")]
    | Annotated[WaveletSpec, Tag("WaveletSpec")]
    | Annotated[_UnknownFilter, Tag("UnknownFilter")],
    Discriminator(
        _tag,
        custom_error_type="filter_type",
        custom_error_message="expected a filter mapping with a name (allowed: "
        + ", ".join(FILTER_NAMES) + ")",
    ),
]
"""One filter of ``analysis.filters:``: a mapping with ``name`` and that family's parameters."""

FILTER_ADAPTER: TypeAdapter[Any] = TypeAdapter(FilterSpec)
FILTER_LIST_ADAPTER: TypeAdapter[list[Any]] = TypeAdapter(list[FilterSpec])


def validate_filters(data: Any) -> list[Any]:
    """A list of filter mappings → spec models (raises pydantic ``ValidationError``)."""
    return FILTER_LIST_ADAPTER.validate_python(data)


# --------------------------------------------------------------------------- CLI form

_INT = re.compile(r"[+-]?\d+")
_FLOAT = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")


def _scalar(text: str) -> Any:
    """CLI value → int, float, bool, None or str (YAML-like plain scalars)."""
    low = text.lower()
    if _INT.fullmatch(text):
        return int(text)
    if _FLOAT.fullmatch(text):
        return float(text)
    if low in ("true", "yes", "on"):
        return True
    if low in ("false", "no", "off"):
        return False
    if low in ("null", "none", "~"):
        return None
    return text


def _problem(err: dict[str, Any], model: type[BaseModel]) -> str:
    loc = [str(x) for x in err["loc"]]
    where = ".".join(loc)
    msg = str(err.get("msg", "invalid")).removeprefix("Value error, ")
    if err["type"] == "extra_forbidden":
        allowed = ", ".join(f for f in model.model_fields if f != "name")
        return f"unknown parameter {where!r} (allowed: {allowed})"
    if err["type"] == "literal_error":
        return f"{where}: {err.get('input')!r} is not allowed (allowed: "\
            f"{(err.get('ctx') or {}).get('expected', '?')})"
    text = msg[:1].lower() + msg[1:]
    if not where:
        return text
    allowed = "" if "(allowed:" in text else field_allowed(model, loc[0])
    return f"{where}: {err.get('input')!r}: {text}" + (f" (allowed: {allowed})" if allowed else "")


def field_allowed(model: type[BaseModel], key: str) -> str:
    """``float > 0.0, ≤ 1.0; forgetting factor …``: the type, bounds and description of a
    parameter ("" for an unknown one)."""
    info = model.model_fields.get(key)
    if info is None:
        return ""
    ann = info.annotation
    kind = getattr(ann, "__name__", None) or str(ann).replace("typing.", "")
    bounds = [f"{op} {getattr(m, attr)}" for m in info.metadata
              for attr, op in (("ge", "≥"), ("gt", ">"), ("le", "≤"), ("lt", "<"))
              if getattr(m, attr, None) is not None]
    desc = f"; {info.description}" if info.description else ""
    return f"{kind}{' ' + ', '.join(bounds) if bounds else ''}{desc}"


def parse_filter_arg(text: str) -> Any:
    """``NAME[:k=v,...]`` (the ``--filter`` option) → a filter spec model.

    Values are plain scalars (``8``, ``0.999``, ``1e-12``, ``true``, ``null``, ``db4``).
    Raises ``ValueError`` with one line naming the parameter and what is allowed.
    """
    name, _, rest = text.strip().partition(":")
    name = name.strip()
    if name not in FILTER_MODELS:
        raise ValueError(
            f"filter {text!r}: unknown filter {name!r} (allowed: {', '.join(FILTER_NAMES)})"
        )
    data: dict[str, Any] = {"name": name}
    for item in (p.strip() for p in rest.split(",")) if rest.strip() else ():
        key, eq, value = item.partition("=")
        key = key.strip()
        if not eq or not key:
            raise ValueError(f"filter {text!r}: {item!r} is not k=v")
        if key in data:
            raise ValueError(f"filter {text!r}: parameter {key!r} given twice")
        data[key] = _scalar(value.strip())
    model = FILTER_MODELS[name]
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        first = exc.errors(include_url=False)[0]
        raise ValueError(f"filter {text!r}: {_problem(dict(first), model)}") from None


def filter_label(spec: _FilterBase) -> str:
    """The spec's ``label``, else its canonical CLI form ``name:k=v,...`` (non-default
    parameters only, field order); :func:`parse_filter_arg` of it gives the same spec."""
    if spec.label:
        return spec.label
    params = spec.model_dump(exclude_defaults=True, exclude={"name", "label"})
    name = str(spec.name)  # type: ignore[attr-defined]
    if not params:
        return name
    parts = []
    for k, v in params.items():
        text = "true" if v is True else "false" if v is False else "null" if v is None else v
        parts.append(f"{k}={text:g}" if isinstance(text, float) else f"{k}={text}")
    return name + ":" + ",".join(parts)
