"""What the report needs from a results directory's campaign: limits and analysis settings.

Source, in order: the ``campaign.yaml`` copy the runner puts in the results directory (gives
file:line:col for errors), else the campaign YAML text stored in the first run file.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from benchctl.analysis import AnalysisSettings
from benchctl.campaign.models import Expectation, Limit
from benchctl.campaign.validation import field_path, validate_model
from benchctl.campaign.yaml_io import load_yaml
from benchctl.errors import ConfigError
from benchctl.report.compute import expect as expect_mod
from benchctl.report.compute import limits as limits_mod


class _CampaignView(BaseModel):
    """The campaign sections the report reads (everything else is ignored here)."""

    model_config = ConfigDict(extra="ignore")

    analysis: AnalysisSettings = Field(default_factory=AnalysisSettings)
    limits: list[Limit] = Field(default_factory=list)
    expect: list[Expectation] = Field(default_factory=list)


@dataclass
class CampaignInfo:
    """Validated analysis settings, limits and expectations, plus where they came from."""

    source: str
    settings: AnalysisSettings
    limits: list[limits_mod.LimitSpec] = field(default_factory=list)
    expectations: list[expect_mod.ExpectSpec] = field(default_factory=list)
    where: Any = None  # loc -> "file:line:col" (None when only text is known)
    #: remarks for the reader, e.g. that the campaign.yaml copy differs from the run files
    notes: list[str] = field(default_factory=list)


def load_campaign_info(copy: Path | None, fallback_text: str | None,
                       fallback_name: str) -> CampaignInfo:
    """Validate ``analysis:``, ``limits:`` and ``expect:``; ConfigError (exit 2) when invalid.

    ``copy`` is the campaign.yaml copy (positions for messages); without it the campaign text
    stored in a run file is used. Unknown metric names in ``limits``/``expect`` are reported
    with the file:line:col of the name.
    """
    if copy is not None:
        loaded = load_yaml(copy, what="a campaign mapping")
        view = validate_model(_CampaignView, loaded)
        where = loaded.where
        source = str(copy)
    else:
        text = fallback_text or ""
        source = f"{fallback_name} (campaign text stored in the run file)"
        try:
            data = yaml.safe_load(text) if text else {}
        except yaml.YAMLError as exc:
            raise ConfigError(f"{source}: campaign YAML does not parse ({exc})") from None
        try:
            view = _CampaignView.model_validate(data if isinstance(data, dict) else {})
        except ValidationError as exc:
            err = exc.errors(include_url=False)[0]
            loc = field_path(err["loc"])
            raise ConfigError(f"{source}: {loc}: {err['msg']}") from None
        where = None
    specs = limits_mod.normalise(view.limits)
    limits_mod.check_known(specs, where)
    expectations = expect_mod.normalise(view.expect)
    limits_mod.check_known(expectations, where, section="expect")
    return CampaignInfo(source=source, settings=view.analysis, limits=specs,
                        expectations=expectations, where=where)
