"""The report's use of :mod:`benchctl.analysis`: one call per run, results as named metrics.

Every number is computed by the analysis library (:func:`benchctl.analysis.analyze_run` for
bench runs, :func:`benchctl.analysis.analyze_samples` for CSV recordings; pure, block-wise
over large records). This module only names the results (metric names of
:mod:`benchctl.report.metrics`, µg-based units) and keeps the arrays the plots need.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from benchctl.analysis import AnalysisSettings, RecordingAnalysis, RunAnalysis
from benchctl.analysis.rate.headline import MEAN_NOTE_PREFIX
from benchctl.report.compute import uncertainty as unc
from benchctl.report.compute.mismatch.sensor import referral_metrics
from benchctl.report.metrics import RAW_OF
from benchctl.report.model import FitTerm, Uncertainty

UG = 1e6  # g -> µg
#: relative difference above which a host-clock rate is not a measurement of the stream
HOST_RATE_TOLERANCE = 0.05

#: IEEE 952 term -> (metric name, unit of the metric; the analysis unit is the same in g).
IEEE_TERMS: dict[str, tuple[str, str]] = {
    "Q": ("quantization_noise", "µg·s"),
    "N": ("velocity_random_walk", "µg/√Hz"),
    "B": ("bias_instability", "µg"),
    "K": ("acceleration_random_walk", "µg/√s"),
    "R": ("rate_ramp", "µg/s"),
}
#: Bench polynomial coefficient attribute -> (metric name, unit).
BENCH_TERMS: dict[str, tuple[str, str]] = {
    "a1_g_s2": ("bench_a1", "µg·s²"),
    "a2_g_s": ("bench_a2", "µg·s"),
    "a3_g": ("bench_a3", "µg"),
    "a4_g_per_s": ("bench_a4", "µg/s"),
    "a5_g_per_s2": ("bench_a5", "µg/s²"),
}
#: metrics an IEEE 952 fit's warnings qualify (each with the record's suffix)
FIT_METRICS: tuple[str, ...] = (
    "fit_chi2_per_dof", "fit_model_adequate", "white_noise_density",
    *(m for m, _ in IEEE_TERMS.values()))
#: the name of the raw record in notes
RAW_RECORD = "raw record (torn spikes kept)"


@dataclass
class Outcome:
    """Named metrics, their uncertainties and plot arrays of one analysed record (units in
    the names; :mod:`benchctl.report.metrics`)."""

    metrics: dict[str, float | int | None] = field(default_factory=dict)
    uncertainty: dict[str, Uncertainty] = field(default_factory=dict)
    peaks_hz: list[float] = field(default_factory=list)
    psd_freq_hz: np.ndarray | None = None
    asd_ug_rthz: np.ndarray | None = None
    tau_s: np.ndarray | None = None
    adev_ug: np.ndarray | None = None
    adev_lo_ug: np.ndarray | None = None
    adev_hi_ug: np.ndarray | None = None
    adev_fits_ug: dict[str, np.ndarray] = field(default_factory=dict)
    fit_terms: list[FitTerm] = field(default_factory=list)
    #: before/after rows of the noise-reduction filters (:func:`filter_rows`)
    filters: list[dict[str, Any]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    #: metric name -> notes that qualify it (each also in ``notes``)
    caveats: dict[str, list[str]] = field(default_factory=dict)

    def put(self, name: str, value: float | int | None, u: Uncertainty | None = None) -> None:
        """Set metric ``name`` and its uncertainty (None: none computed)."""
        self.metrics[name] = value
        if u is not None:
            self.uncertainty[name] = u
        else:
            self.uncertainty.pop(name, None)

    def note(self, text: str, about: tuple[str, ...] = ()) -> None:
        """Add a note; ``about``: the metrics it qualifies (a caveat shown at the number)."""
        if text not in self.notes:
            self.notes.append(text)
        for name in about:
            self.caveats.setdefault(name, []).append(text)


def settings_from(section: dict[str, Any] | None) -> AnalysisSettings:
    """The analysis room's settings model for a campaign's ``analysis:`` mapping."""
    return AnalysisSettings.model_validate(section or {})


def _noise(rec: RecordingAnalysis, out: Outcome, suffix: str = "") -> None:
    """The noise metrics of one record (µg-based units; the names of
    :data:`benchctl.report.metrics.RAW_OF` + ``suffix``), their uncertainties, and the fit
    warnings as notes qualifying them."""
    ci = rec.noise_density_ci_ug_rthz
    out.put(f"noise_density{suffix}", rec.noise_density_ug_rthz,
            None if ci is None else unc.interval(ci[0], ci[1], 0.683, rec.noise_density_dof))
    av = rec.allan
    found = unc.adev_minimum(av)
    if found is not None:
        k, dev_ci, tau_range = found
        out.put(f"adev_min{suffix}", float(av.adev_g[k]) * UG, dev_ci)
        out.put(f"tau_at_adev_min{suffix}", float(av.tau_s[k]), tau_range)
    where = f" of the {RAW_RECORD}" if suffix else ""
    about_min = (f"adev_min{suffix}", f"tau_at_adev_min{suffix}")
    for w in av.warnings:  # where the ADEV intervals rest on a model
        out.note(f"Allan deviation{where}: {w}", about_min)
    if av.minimum is not None and av.minimum.note:  # minimum at the grid's edge
        out.note(f"Allan deviation{where}: {av.minimum.note}", about_min)
    if rec.fit is not None:
        fit = rec.fit
        for name, t in fit.terms.items():
            metric = IEEE_TERMS[name][0] + suffix
            out.put(metric, t.value * UG if t.supported and t.value is not None else None,
                    unc.term(t))
        n = fit.terms.get("N")
        if n is not None:
            out.put(f"white_noise_density{suffix}", fit.white_density_one_sided_ug_rthz,
                    unc.scaled(unc.term(n), math.sqrt(2.0)))
        out.put(f"fit_chi2_per_dof{suffix}", float(fit.chi2_per_dof))
        out.put(f"fit_model_adequate{suffix}", int(bool(fit.model_adequate)))
        about = tuple(m + suffix for m in FIT_METRICS)
        for w in fit.warnings:
            out.note(f"noise fit{where}: {w}", about)
    if rec.bench_fit is not None:
        for attr, (metric, _unit) in BENCH_TERMS.items():
            out.put(metric + suffix, getattr(rec.bench_fit, attr) * UG)
        about = tuple(m + suffix for m, _ in BENCH_TERMS.values())
        for w in rec.bench_fit.warnings:
            out.note(f"bench model{where}: {w}", about)
    for n_text in rec.notes:
        out.note(f"the {RAW_RECORD}: {n_text}" if suffix else n_text)


def _recording(rec: RecordingAnalysis, out: Outcome) -> None:
    _noise(rec, out)
    out.filters = filter_rows(rec)
    out.put("peak_count", int(rec.lines.freq_hz.size))
    found = rec.comb.found
    out.put("peak_spacing", rec.comb.spacing_hz if found else None,
            unc.stderr(rec.comb.spacing_stderr_hz) if found else None)
    out.peaks_hz = [float(f) for f in np.sort(rec.lines.freq_hz)]
    out.psd_freq_hz = rec.psd.freq_hz
    out.asd_ug_rthz = rec.psd.asd_ug_rthz()
    av = rec.allan
    out.tau_s = av.tau_s
    out.adev_ug = av.adev_g * UG
    out.adev_lo_ug = av.ci_low_g * UG
    out.adev_hi_ug = av.ci_high_g * UG
    if rec.fit is not None:
        out.fit_terms = [unc.fit_term(name, t, IEEE_TERMS[name][1])
                         for name, t in rec.fit.terms.items()]
        model = rec.fit.model_avar_g2(av.tau_s)
        out.adev_fits_ug["IEEE 952 fit"] = np.sqrt(model) * UG
    if rec.bench_fit is not None:
        out.adev_fits_ug["bench model a1..a5"] = rec.bench_fit.model_adev_g(av.tau_s) * UG
    if rec.fit_error:
        out.note(f"noise fit: {rec.fit_error}")


def from_run_analysis(ra: RunAnalysis) -> Outcome:
    """Metrics of a bench run (see docs/report.md for the names)."""
    out = Outcome()
    out.put("frame_rate", ra.frame_rate_hz)
    out.put("payload_rate", ra.payload_bits_per_s)
    host = ra.payload_bits_per_s_host
    mcu = ra.payload_bits_per_s
    if host and mcu and abs(host / mcu - 1) > HOST_RATE_TOLERANCE:
        out.note(
            f"host-clock payload rate {host:.4g} bit/s disagrees with the MCU counters "
            f"({ra.payload_bits_per_s:.4g} bit/s) by more than {HOST_RATE_TOLERANCE:.0%}: the "
            "host clock did not follow the stream (e.g. a virtual-time bench); not reported")
        host = None
    out.put("payload_rate_host", host)
    reps = ra.repeats
    out.put("repeats", reps.repeat_count)
    out.put("mean_repeats", reps.mean_repeats, unc.stderr(reps.mean_repeats_stderr))
    est = ra.update_rate
    ok = est.observable and est.update_rate_hz is not None
    out.put("update_rate", est.update_rate_hz if ok else None,
            unc.stderr(est.update_rate_stderr_hz) if ok else None)
    out.put("actual_update_rate", ra.effective_update_hz_mode,
            unc.repeats_bound(mcu, reps.repeat_count)
            if ra.effective_update_hz_mode is not None else None)
    out.put("update_rate_mean_repeats", ra.effective_update_hz_mean,
            unc.stderr(ra.effective_update_hz_mean_stderr))
    out.put("update_rate_beat", ra.update_rate_beat_hz,
            unc.stderr(ra.update_rate_beat_stderr_hz) if ra.update_rate_beat_hz else None)
    if not est.observable:
        out.note(f"update-rate estimator: {est.reason}")
    out.put("torn_reads", ra.torn.count)
    out.put("beat", ra.beat_hz,
            unc.stderr(ra.beat_stderr_hz) if ra.beat_hz is not None else None)
    out.put("beat_alias_order", ra.beat_alias_order)
    out.put("predicted_beat", ra.beat_predicted_hz)
    out.put("predicted_beat_alias_order", ra.beat_predicted_alias_order)
    out.put("beat_mismatch", None if ra.beat_agrees is None else int(not ra.beat_agrees))
    out.put("predicted_update_rate", ra.update_rate_predicted_hz)
    out.put("expected_peak_spacing", ra.comb_expected_hz)
    out.put("peak_spacing_read_sync", (None if ra.comb_read_synchronous is None
                                       else int(ra.comb_read_synchronous)))
    for t in ra.notes:
        if t.startswith(MEAN_NOTE_PREFIX):  # the mean-repeats rate against the headline
            out.note(t, ("update_rate_mean_repeats", "mean_repeats"))
        else:
            out.note(f"beat: {t}")
    _recording(ra.recording, out)
    referral_metrics(ra.referral, out)  # the noise referred to the sensor
    raw = ra.recording_raw
    if raw is not None:
        if raw is ra.recording:  # the same record: the same numbers under both names
            for name in RAW_OF:
                if name in out.metrics:
                    out.put(f"{name}_raw", out.metrics[name], out.uncertainty.get(name))
        else:
            _noise(raw, out, "_raw")
        if raw is not ra.recording and raw.allan.tau_s.size == ra.recording.allan.tau_s.size:
            out.adev_fits_ug["ADEV raw (torn spikes kept)"] = raw.allan.adev_g * UG
    return out


def from_recording(rec: RecordingAnalysis) -> Outcome:
    """Metrics of an external recording (noise metrics only)."""
    out = Outcome()
    _recording(rec, out)
    return out


# ------------------------------------------------------------- noise-reduction filters


def _terms(fit: Any) -> dict[str, dict[str, Any]]:
    if fit is None:
        return {}
    out = {}
    for name, t in fit.terms.items():
        out[name] = {
            "unit": IEEE_TERMS[name][1], "supported": bool(t.supported),
            "value": None if t.value is None else t.value * UG,
            "low": None if t.low is None else t.low * UG,
            "high": None if t.high is None else t.high * UG,
            "upper_bound": None if t.upper_bound is None else t.upper_bound * UG,
        }
    return out


def filter_rows(rec: Any) -> list[dict[str, Any]]:
    """Before/after rows of the noise-reduction filters of a ``RecordingAnalysis`` (empty
    without filters): the unfiltered record first (label ``raw``, its own fit's terms), then
    one row per filter with its delay (s), bandwidth (Hz), noise density (µg/√Hz) and ratio,
    ``settled_tau_s`` (s; the filtered record is fitted from there on, None: nowhere) and
    ``settled`` (how that τ was found), ``model_adequate`` of that fit, every IEEE 952 term
    of the raw fit compared (:class:`benchctl.analysis.filters.change.TermChange`: the after
    side's ``supported``/``value``/``low``/``high``/``upper_bound``/``tau_min_s``/
    ``tau_max_s``/``source`` at the top level as in the raw row, ``before`` the side it is
    compared with, both in µg units; ``ratio`` after/before with its interval ``ratio_low`` …
    ``ratio_high`` (None: unknown or unbounded), ``status`` changed / unchanged / removed
    (bound) / not resolved, ``caveat``, ``basis`` how the sides were obtained;
    docs/analysis/filters.md), and ``response``: its
    measured delay and bandwidth (:func:`response_summary`)."""
    if not rec.filtered:
        return []

    def ug(v: float | None) -> float | None:
        return None if v is None else v * UG

    def side(sd: Any) -> dict[str, Any]:  # one side of a comparison (µg units, τ in s)
        return {"supported": sd.supported, "value": ug(sd.value), "low": ug(sd.low),
                "high": ug(sd.high), "upper_bound": ug(sd.upper_bound),
                "tau_min_s": sd.tau_min_s, "tau_max_s": sd.tau_max_s, "source": sd.source}

    def change(c: Any) -> dict[str, Any]:  # the after side at the top level, as raw terms
        return {"unit": IEEE_TERMS[c.name][1], **side(c.after), "before": side(c.before),
                "ratio": c.ratio, "ratio_low": c.ratio_low, "ratio_high": c.ratio_high,
                "status": c.status, "caveat": c.caveat, "basis": c.basis}

    rows = [{"label": "raw", "causal": True, "delay_s": 0.0, "bandwidth_hz": None,
             "description": "the analysed record, unfiltered",
             "noise_density": rec.noise_density_ug_rthz, "noise_density_ratio": 1.0,
             "model_adequate": getattr(rec.fit, "model_adequate", None),
             "settled_tau_s": None, "settled": "", "terms": _terms(rec.fit), "response": None}]
    for fa in rec.filtered:
        a, f = fa.analysis, fa.filter
        rows.append({
            "label": fa.label, "causal": f.get("causal"), "delay_s": f.get("delay_s"),
            "bandwidth_hz": f.get("bandwidth_hz"), "description": f.get("description", ""),
            "noise_density": a.noise_density_ug_rthz,
            "noise_density_ratio": (a.noise_density_ug_rthz / rec.noise_density_ug_rthz
                                    if rec.noise_density_ug_rthz else None),
            "model_adequate": getattr(a.fit, "model_adequate", None),
            "settled_tau_s": fa.settled_tau_s, "settled": fa.settled,
            "terms": {c.name: change(c) for c in fa.changes},
            "response": response_summary(fa.response),
        })
    return rows


#: scalars of a :class:`benchctl.analysis.filters.FilterResponse` kept in the report
RESPONSE_SCALARS = ("bandwidth_3db_hz", "noise_bandwidth_hz", "delay_s", "step_delay_s",
                    "rise_time_s", "tau_unchanged_s", "tau_settled_s", "adev_ratio_settled",
                    "lti", "causal", "rate_hz",
                    "input_white_g_rthz", "input_random_walk_g_rts", "step_g", "n_samples",
                    "method")


def response_summary(resp: Any) -> dict[str, Any] | None:
    """The measured delay/bandwidth scalars of one filter (s, Hz, g; None: not measured)."""
    if resp is None:
        return None
    return {k: getattr(resp, k) for k in RESPONSE_SCALARS}
