"""The ``metadata:`` block of a campaign and ``benchctl run --md key=value``: the
experiment's free key/values (operator, device under test, temperature, a note …).

Keys are names (letters, digits, ``_ . -``, starting with a letter, ≤ 64 characters) other
than the run settings and identity (``report -k key=value`` selects on both); values are text
(≤ 1000 characters) or finite numbers. They are stored in every run file (``/metadata``
attributes, docs/data-format.md) and shown by the report.
"""

from __future__ import annotations

import math
import re
from typing import Annotated, Any

from pydantic import AfterValidator

from benchctl.campaign.spec import RunSpec

#: ``metadata:`` keys: letters, digits, ``_ . -``, starting with a letter (≤ 64 characters)
METADATA_KEY = re.compile(r"^[A-Za-z][A-Za-z0-9_.-]{0,63}$")
#: longest ``metadata:`` text value, characters
METADATA_TEXT_MAX = 1000
#: names a metadata key may not take: the run settings and identity (``-k key=value`` selects
#: on both, so a key must say which one it means)
RESERVED_METADATA_KEYS = frozenset({"run_id", "campaign", "index", *RunSpec.model_fields})


def check_metadata_key(key: str) -> str:
    """A ``metadata:`` key (see :data:`METADATA_KEY`); ValueError naming what is allowed."""
    if not METADATA_KEY.fullmatch(key):
        raise ValueError(f"key {key[:70]!r} is not allowed (allowed: letters, digits, '_', "
                         "'.', '-'; 1-64 characters, starting with a letter)")
    if key in RESERVED_METADATA_KEYS:
        raise ValueError(f"key {key!r} is a run setting (allowed: any other name, e.g. "
                         f"'{key}_note')")
    return key


def check_metadata_value(value: Any) -> str | int | float:
    """A ``metadata:`` value: text (≤ 1000 characters) or a finite number; ValueError else."""
    if isinstance(value, bool) or not isinstance(value, str | int | float):
        what = "true/false" if isinstance(value, bool) else type(value).__name__
        raise ValueError(f"{what} is not allowed (allowed: text or a number; quote a date "
                         "or a word like yes)")
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"{value} is not allowed (allowed: text or a finite number)")
    if isinstance(value, str) and len(value) > METADATA_TEXT_MAX:
        raise ValueError(f"text of {len(value)} characters is not allowed (allowed: at most "
                         f"{METADATA_TEXT_MAX})")
    return value


def parse_metadata_args(items: list[str]) -> dict[str, str | int | float]:
    """``run --md key=value`` items -> metadata; a value that reads as an integer or a finite
    decimal number is stored as that number, any other as text. ValueError (one line naming
    the item and what is allowed) for an item without ``=`` or a bad key/value."""
    out: dict[str, str | int | float] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep:
            raise ValueError(f"--md {item}: expected key=value (e.g. --md operator=Ann)")
        value: str | int | float = text
        for kind in (int, float):
            try:
                value = kind(text)
                break
            except ValueError:
                continue
        if isinstance(value, float) and not math.isfinite(value):
            value = text
        try:
            out[check_metadata_key(key.strip())] = check_metadata_value(value)
        except ValueError as exc:
            raise ValueError(f"--md {item}: {exc}") from None
    return out


MetadataKey = Annotated[str, AfterValidator(check_metadata_key)]
MetadataValue = Annotated[Any, AfterValidator(check_metadata_value)]
