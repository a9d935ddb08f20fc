"""benchctl.analysis.filters — noise-reduction filters, applied to a record before analysis.

Families (one module each): :mod:`.adaptive` (RLS and normalised-LMS one-step predictors),
:mod:`.kalman` (random-walk Kalman filter, noise from the record's own N and K),
:mod:`.wavelet` (PyWavelets thresholding, universal or SURE, hard or soft). :mod:`.spec`
holds the strict pydantic models (``FilterSpec``, a discriminated union on ``name``) and
:func:`parse_filter_arg` for ``--filter NAME[:k=v,...]``; :func:`apply_filter` applies one;
:func:`filter_response` measures delay and bandwidth on synthetic inputs.
Conventions and measurements: docs/analysis/filters.md.
"""

from __future__ import annotations

from benchctl.analysis.filters.apply import apply_filter, apply_filters, needs_noise_terms
from benchctl.analysis.filters.base import FilteredRecord
from benchctl.analysis.filters.kalman import noise_terms_from_fit, steady_response
from benchctl.analysis.filters.response import FilterResponse, filter_response
from benchctl.analysis.filters.spec import (
    FILTER_LIST_ADAPTER,
    FILTER_MODELS,
    FILTER_NAMES,
    FilterSpec,
    KalmanSpec,
    LmsSpec,
    RlsSpec,
    WaveletSpec,
    filter_label,
    parse_filter_arg,
    validate_filters,
)

__all__ = [
    "FILTER_LIST_ADAPTER",
    "FILTER_MODELS",
    "FILTER_NAMES",
    "FilterResponse",
    "FilterSpec",
    "FilteredRecord",
    "KalmanSpec",
    "LmsSpec",
    "RlsSpec",
    "WaveletSpec",
    "apply_filter",
    "apply_filters",
    "filter_label",
    "filter_response",
    "needs_noise_terms",
    "noise_terms_from_fit",
    "parse_filter_arg",
    "steady_response",
    "validate_filters",
]
