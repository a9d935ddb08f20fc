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

from typing import TYPE_CHECKING

from benchctl.analysis._lazy import lazy_exports

# Imported on first use (PEP 562): ``benchctl validate`` reads the specs (pydantic only) through
# AnalysisSettings and must not load scipy (response), numba (the compiled recursions) or
# PyWavelets with them.
__getattr__, __dir__ = lazy_exports(__name__, {
    "apply_filter": ".apply",
    "apply_filters": ".apply",
    "needs_noise_terms": ".apply",
    "FilteredRecord": ".base",
    "noise_terms_from_fit": ".kalman",
    "steady_response": ".kalman",
    "FilterResponse": ".response",
    "filter_response": ".response",
    "FILTER_LIST_ADAPTER": ".spec",
    "FILTER_MODELS": ".spec",
    "FILTER_NAMES": ".spec",
    "FilterSpec": ".spec",
    "KalmanSpec": ".spec",
    "LmsSpec": ".spec",
    "RlsSpec": ".spec",
    "WaveletSpec": ".spec",
    "filter_label": ".spec",
    "parse_filter_arg": ".spec",
    "validate_filters": ".spec",
})

if TYPE_CHECKING:  # static checkers and IDEs see the eager imports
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
