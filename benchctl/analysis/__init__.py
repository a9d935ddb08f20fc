"""benchctl.analysis — pure analysis functions (arrays in, typed results out, no I/O).

Entry points: :func:`analyze_run` (bench runs), :func:`analyze_samples` (any recording) with
:class:`AnalysisSettings`; :mod:`.pipeline` is the one place that composes the rooms, one
sub-package a quantity: :mod:`.rate` (repeat counts, update rate, timestamps), :mod:`.beat`
(torn reads, the torn-event beat, the run's beat), :mod:`.spectrum` (Welch PSD, noise
density), :mod:`.comb` (lines, the comb detector, where a comb must sit), :mod:`.allan`
(OADEV, EDF, CIs), :mod:`.fit` (IEEE 952 and bench polynomial fits), :mod:`.filters`
(noise-reduction filters; :mod:`.filtered` analyses a record after each) and
:mod:`.calibration` (bench calibration fits). Conventions: docs/analysis.md.

The names below are imported on first use (PEP 562), so importing one submodule (e.g. the
settings for ``benchctl validate``) does not load scipy.signal/scipy.stats and numba.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from benchctl.analysis._lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(__name__, {
    "AllanResult": "benchctl.analysis.allan.deviation",
    "AnalysisSettings": "benchctl.analysis.settings",
    "BeatEstimate": "benchctl.analysis.beat.estimate",
    "BenchPolyFit": "benchctl.analysis.fit.ieee952",
    "Comb": "benchctl.analysis.comb.lines",
    "Ieee952Fit": "benchctl.analysis.fit.model",
    "Lines": "benchctl.analysis.comb.lines",
    "NoiseDensity": "benchctl.analysis.spectrum.density",
    "NoiseTerm": "benchctl.analysis.fit.model",
    "Psd": "benchctl.analysis.spectrum.welch",
    "RecordingAnalysis": "benchctl.analysis.pipeline",
    "RepairedSource": "benchctl.analysis.beat.torn",
    "RepeatStats": "benchctl.analysis.rate.repeats",
    "RunAnalysis": "benchctl.analysis.pipeline",
    "TornEventSource": "benchctl.analysis.beat.torn",
    "TornReads": "benchctl.analysis.beat.torn",
    "UpdateRateEstimate": "benchctl.analysis.rate.update_rate",
    "allan": "benchctl.analysis.allan.deviation",
    "analyze_run": "benchctl.analysis.pipeline",
    "analyze_samples": "benchctl.analysis.pipeline",
    "change_indices": "benchctl.analysis.rate.repeats",
    "comb_nperseg": "benchctl.analysis.comb.psd",
    "comb_psd": "benchctl.analysis.comb.psd",
    "comb_spacing": "benchctl.analysis.comb.lines",
    "detect_comb": "benchctl.analysis.comb.detect",
    "detect_torn": "benchctl.analysis.beat.torn",
    "effective_update_rate_hz": "benchctl.analysis.rate.repeats",
    "estimate_torn_beat": "benchctl.analysis.beat.estimate",
    "estimate_update_rate": "benchctl.analysis.rate.update_rate",
    "find_lines": "benchctl.analysis.comb.lines",
    "fit_bench_poly": "benchctl.analysis.fit.ieee952",
    "fit_ieee952": "benchctl.analysis.fit.ieee952",
    "host_payload_bits_per_s": "benchctl.analysis.rate.repeats",
    "mcu_payload_bits_per_s": "benchctl.analysis.rate.repeats",
    "noise_density": "benchctl.analysis.spectrum.density",
    "noise_density_ug_rthz": "benchctl.analysis.spectrum.density",
    "psd_peak_interval": "benchctl.analysis.comb.detect",
    "repair": "benchctl.analysis.beat.torn",
    "repeat_stats": "benchctl.analysis.rate.repeats",
    "repeat_stats_from_histogram": "benchctl.analysis.rate.repeats",
    "tau_grid": "benchctl.analysis.allan.core",
    "torn_indices": "benchctl.analysis.beat.torn",
    "torn_mask": "benchctl.analysis.beat.torn",
    "welch_psd": "benchctl.analysis.spectrum.welch",
})

if TYPE_CHECKING:  # static checkers and IDEs see the eager imports
    from benchctl.analysis.allan.core import tau_grid
    from benchctl.analysis.allan.deviation import AllanResult, allan
    from benchctl.analysis.beat.estimate import BeatEstimate, estimate_torn_beat
    from benchctl.analysis.beat.torn import (
        RepairedSource,
        TornEventSource,
        TornReads,
        detect_torn,
        repair,
        torn_indices,
        torn_mask,
    )
    from benchctl.analysis.comb.detect import detect_comb, psd_peak_interval
    from benchctl.analysis.comb.lines import Comb, Lines, comb_spacing, find_lines
    from benchctl.analysis.comb.psd import comb_nperseg, comb_psd
    from benchctl.analysis.fit.ieee952 import BenchPolyFit, fit_bench_poly, fit_ieee952
    from benchctl.analysis.fit.model import Ieee952Fit, NoiseTerm
    from benchctl.analysis.pipeline import (
        RecordingAnalysis,
        RunAnalysis,
        analyze_run,
        analyze_samples,
    )
    from benchctl.analysis.rate.repeats import (
        RepeatStats,
        change_indices,
        effective_update_rate_hz,
        host_payload_bits_per_s,
        mcu_payload_bits_per_s,
        repeat_stats,
        repeat_stats_from_histogram,
    )
    from benchctl.analysis.rate.update_rate import UpdateRateEstimate, estimate_update_rate
    from benchctl.analysis.settings import AnalysisSettings
    from benchctl.analysis.spectrum.density import (
        NoiseDensity,
        noise_density,
        noise_density_ug_rthz,
    )
    from benchctl.analysis.spectrum.welch import Psd, welch_psd

__all__ = [
    "AllanResult",
    "AnalysisSettings",
    "BeatEstimate",
    "BenchPolyFit",
    "Comb",
    "Ieee952Fit",
    "Lines",
    "NoiseDensity",
    "NoiseTerm",
    "Psd",
    "RecordingAnalysis",
    "RepairedSource",
    "RepeatStats",
    "RunAnalysis",
    "TornEventSource",
    "TornReads",
    "UpdateRateEstimate",
    "allan",
    "analyze_run",
    "analyze_samples",
    "change_indices",
    "comb_nperseg",
    "comb_psd",
    "comb_spacing",
    "detect_comb",
    "detect_torn",
    "effective_update_rate_hz",
    "estimate_torn_beat",
    "estimate_update_rate",
    "find_lines",
    "fit_bench_poly",
    "fit_ieee952",
    "host_payload_bits_per_s",
    "mcu_payload_bits_per_s",
    "noise_density",
    "noise_density_ug_rthz",
    "psd_peak_interval",
    "repair",
    "repeat_stats",
    "repeat_stats_from_histogram",
    "tau_grid",
    "torn_indices",
    "torn_mask",
    "welch_psd",
]
