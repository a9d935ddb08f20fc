"""The report's metric names: one registry for tables, JSON, CSV and ``limits:``.

Every per-run number the report prints is one of these names, with a fixed unit. Campaign
``limits:`` refer to them (``metric: noise_density``); an unknown name is an input error.
The list is documented in docs/report.md (keep both in sync; a test checks it).
"""

from __future__ import annotations

from dataclasses import dataclass

#: how each kind of number is known (the ``uncertainty`` of :class:`MetricDef`)
COUNT = "exact: a count"
DECISION = "exact: a decision of the analysis (its basis is in the run's notes)"
MCU = "exact: to one MCU tick (relative 1/TICKS); the MCU clock's own error is not included"
PREDICTION = "prediction: of the bench profile, not a measurement (no statistical uncertainty)"
STDERR = "1σ standard error"
TERM = ("1σ interval (sandwich covariance of the IEEE 952 fit) when the data support the "
        "term; else no value and an upper bound (√(c + 2σ) of the last fit holding it, "
        "capped by the simultaneous 99 % envelope)")
BENCH = ("none computed: ordinary least squares on ADEV as the bench publishes it (no "
         "error model)")


@dataclass(frozen=True)
class MetricDef:
    """One metric: its name, unit (SI-ish text, "" for counts), a one-line meaning and how
    its uncertainty is stated (``uncertainty``: what the interval is, where it comes from)."""

    name: str
    unit: str
    description: str
    integer: bool = False
    uncertainty: str = ""

    def column(self) -> str:
        """Column title with the unit, as used in summary.csv (``update_rate [Hz]``)."""
        return f"{self.name} [{self.unit}]" if self.unit else self.name


def _fit(name: str, unit: str, text: str) -> MetricDef:
    return MetricDef(name, unit, text, uncertainty=TERM)


REFERRED = ("1σ-equivalent interval of the referral (docs/analysis/mismatch.md): the fit's or "
            "the density's own interval through the mismatch law, the update rate's error and "
            "the model error of repaired duplicates in quadrature (none: not referable, or "
            "withheld with a note)")
FACTOR = (f"{STDERR} of the factor from the update rate's error and the repaired duplicates' "
          "model error only (not the fit's)")
#: the read/update mismatch and the noise referred to the sensor (docs/analysis/mismatch.md)
_SENSOR: tuple[MetricDef, ...] = (
    MetricDef("mismatch_ratio", "", "read/update ratio f_r/f_u: frame_rate / the update rate "
              "the referral used (measured, else the bench profile's)",
              uncertainty=f"{STDERR} propagated from the update rate's"),
    MetricDef("mismatch_regime", "", "-1 skip (f_r/f_u < 0.975), 0 near-synchronous, +1 hold "
              "(f_r/f_u > 1.025)", integer=True, uncertainty=DECISION),
    MetricDef("noise_density_sensor", "µg/√Hz", "noise_density referred to the sensor (its "
              "own band density, the read/update mismatch undone)", uncertainty=REFERRED),
    MetricDef("velocity_random_walk_sensor", "µg/√Hz", "velocity_random_walk N referred to "
              "the sensor", uncertainty=REFERRED),
    MetricDef("acceleration_random_walk_sensor", "µg/√s", "acceleration_random_walk K "
              "referred to the sensor", uncertainty=REFERRED),
    MetricDef("mismatch_factor_noise_density", "", "noise_density / noise_density_sensor: the "
              "mismatch law's k'/k used for the density", uncertainty=FACTOR),
    MetricDef("mismatch_factor_velocity_random_walk", "", "velocity_random_walk / "
              "velocity_random_walk_sensor: the law's N'/N used", uncertainty=FACTOR),
    MetricDef("mismatch_factor_acceleration_random_walk", "", "acceleration_random_walk / "
              "acceleration_random_walk_sensor: the law's K'/K used", uncertainty=FACTOR),
)

_DEFS: tuple[MetricDef, ...] = (
    MetricDef("frames", "", "stream frames decoded from the raw bytes", integer=True,
              uncertainty=COUNT),
    MetricDef("sync_losses", "", "times the frame decoder lost and re-acquired sync", integer=True,
              uncertainty=COUNT),
    MetricDef("discarded_bytes", "B", "raw bytes dropped while out of sync", integer=True,
              uncertainty=COUNT),
    MetricDef("crc_errors", "", "checked frames rejected for a wrong CRC (none: paper format)",
              integer=True, uncertainty=COUNT),
    MetricDef("lost_frames", "", "frames missing by the checked frames' SEQ (none: paper format)",
              integer=True, uncertainty=COUNT),
    MetricDef("torn_reads", "", "values whose high and low byte come from different updates",
              integer=True, uncertainty=COUNT),
    MetricDef("duration", "s", "recording length on the MCU time base (TICKS / TICKHZ)",
              uncertainty=MCU),
    MetricDef("frame_rate", "Hz", "received frames per second (MCU counters)", uncertainty=MCU),
    MetricDef("payload_rate", "bit/s", "received payload bits per second, 24 bits per frame"
              " (MCU counters)", uncertainty=MCU),
    MetricDef("payload_rate_host", "bit/s", "received payload bits per second (host clock)",
              uncertainty="none computed: host chunk arrival times (left empty, with a note, "
              "when it disagrees with the MCU counters by more than 5 %)"),
    MetricDef("repeats", "", "repeat count: most frequent number of frames carrying one update",
              integer=True, uncertainty=COUNT),
    MetricDef("mean_repeats", "", "mean frames per update (runs within ±1 of the repeat count)",
              uncertainty=f"{STDERR}: the cluster's run-length spread / √(runs in it), as if "
              "the runs were independent"),
    MetricDef("update_rate", "Hz", "sensor update rate: phase-connected fit to the instants "
              "the value changes (none: fewer than 2 frames per update, see update_rate_beat)",
              uncertainty=f"{STDERR} of the phase-connected fit (residual scatter)"),
    MetricDef("actual_update_rate", "Hz", "the paper's actual update rate = payload_rate / "
              "(24 x repeats), the integer repeat count", uncertainty="bound: the integer "
              "repeat count is ⌊P⌋ or ⌈P⌉ of the true frames per update P, so payload_rate / "
              "(24 x (repeats ± 1)) encloses the update rate"),
    MetricDef("update_rate_mean_repeats", "Hz", "payload_rate / (24 x mean_repeats)",
              uncertainty=f"{STDERR} propagated from mean_repeats' (merges that depend on the "
              "run length bias it beyond that: a note says so when it differs from "
              "update_rate by more than 2 combined standard errors)"),
    MetricDef("update_rate_beat", "Hz", "update rate from the torn-event beat: frame_rate x"
              " (k ± beat / frame_rate), sign resolved (none: not resolved)",
              uncertainty=f"{STDERR} of the torn-event beat"),
    MetricDef("update_rate_error", "%", "update_rate (else update_rate_beat, else"
              " update_rate_mean_repeats) relative to the nominal ODR",
              uncertainty=f"{STDERR} of the rate it uses, in % of the nominal ODR"),
    MetricDef("predicted_update_rate", "Hz", "update rate the bench profile predicts",
              uncertainty=PREDICTION),
    MetricDef("predicted_frame_rate", "Hz", "frame rate the bench profile predicts",
              uncertainty=PREDICTION),
    MetricDef("predicted_beat", "Hz", "|update rate - k x frame rate|, k = round(update rate /"
              " frame rate), the bench profile predicts", uncertainty=PREDICTION),
    MetricDef("predicted_beat_alias_order", "", "k of predicted_beat (0: ≥ 2 reads per update)",
              integer=True, uncertainty=PREDICTION),
    MetricDef("beat", "Hz", "measured |update rate - k x frame rate|: change-instant update rate,"
              " else torn-event series, else PSD comb (none: not measured or ambiguous)",
              uncertainty=f"{STDERR} of the estimator it comes from"),
    MetricDef("beat_alias_order", "", "k of the measured beat (none: not resolved)",
              integer=True, uncertainty=DECISION),
    MetricDef("beat_mismatch", "", "1 when beat disagrees with predicted_beat (value or k), 0"
              " when it agrees", integer=True, uncertainty=DECISION),
    MetricDef("peak_count", "", "lines detected in the PSD", integer=True, uncertainty=COUNT),
    MetricDef("peak_spacing", "Hz", "spacing of the PSD's line comb (none: no comb)",
              uncertainty=f"{STDERR} of the comb detector's spacing fit"),
    MetricDef("expected_peak_spacing", "Hz", "spacing a read-synchronous comb has: |f_u - k x"
              " frame rate| when f_u >= frame rate, else |frame rate - n x f_u|, n = round("
              "frame rate / f_u); f_u measured, else predicted",
              uncertainty="none computed: the comb check's tolerance is in the run's notes"),
    MetricDef("peak_spacing_read_sync", "", "1 when peak_spacing is expected_peak_spacing or"
              " follows from it (a folded tooth, a small ratio: see the run's notes), 0 when"
              " not related (none: no comb)", integer=True, uncertainty=DECISION),
    MetricDef("noise_density", "µg/√Hz", "one-sided amplitude spectral density over the"
              " density band (estimator: docs/analysis/spectrum.md)",
              uncertainty="68.3 % interval from the Welch average's degrees of freedom "
              "(the analysis' noise_density_ci_ug_rthz; none when it does not compute one)"),
    MetricDef("white_noise_density", "µg/√Hz", "one-sided white density from the fit (√2 x N)",
              uncertainty="√2 x N's 1σ interval, or √2 x its upper bound"),
    MetricDef("adev_min", "µg", "minimum of the Allan deviation",
              uncertainty="the analysis' interval of the minimum (AllanResult.minimum: an "
              "interval for the smallest true ADEV over the grid, at least 68.3 % by "
              "construction; docs/analysis/allan.md) "
              "when it computes one, else the Allan deviation's interval at that τ (level: "
              "the analysis setting confidence, 68.3 % by default; the minimum over τ is "
              "biased low and that interval does not include the selection)"),
    MetricDef("tau_at_adev_min", "s", "averaging time of the Allan-deviation minimum",
              uncertainty="range: the contiguous τ around it whose ADEV interval overlaps "
              "the minimum's (not a statistical interval)"),
    MetricDef("fit_chi2_per_dof", "", "IEEE 952 fit: χ²/dof of the model on the points used"
              " (full AVAR covariance, stated floor)", uncertainty="a test statistic: above 3"
              " the power-law model does not describe the data (fit_model_adequate 0)"),
    MetricDef("fit_model_adequate", "", "IEEE 952 fit: 1 when the power-law model describes"
              " the data, 0 when not (χ²/dof above 3 or τ points excluded: see the notes)",
              integer=True, uncertainty=DECISION),
    _fit("quantization_noise", "µg·s", "IEEE 952 fit: quantization noise Q"),
    _fit("velocity_random_walk", "µg/√Hz", "IEEE 952 fit: velocity random walk N"),
    _fit("bias_instability", "µg", "IEEE 952 fit: bias instability B"),
    _fit("acceleration_random_walk", "µg/√s", "IEEE 952 fit: acceleration random walk K"),
    _fit("rate_ramp", "µg/s", "IEEE 952 fit: rate ramp R"),
    *_SENSOR,
    MetricDef("bench_a1", "µg·s²", "bench model σ(τ) = Σ a_i τ^(i-3): a1", uncertainty=BENCH),
    MetricDef("bench_a2", "µg·s", "bench model: a2", uncertainty=BENCH),
    MetricDef("bench_a3", "µg", "bench model: a3", uncertainty=BENCH),
    MetricDef("bench_a4", "µg/s", "bench model: a4", uncertainty=BENCH),
    MetricDef("bench_a5", "µg/s²", "bench model: a5", uncertainty=BENCH),
)
#: Noise metrics repeated for the raw record of a run (torn spikes kept), suffix ``_raw``.
RAW_OF: tuple[str, ...] = (
    "noise_density", "white_noise_density", "adev_min", "tau_at_adev_min", "fit_chi2_per_dof",
    "fit_model_adequate", "quantization_noise", "velocity_random_walk", "bias_instability",
    "acceleration_random_walk", "rate_ramp", "bench_a1", "bench_a2", "bench_a3", "bench_a4",
    "bench_a5",
)
_BASE = {m.name: m for m in _DEFS}
_DEFS += tuple(
    MetricDef(f"{n}_raw", _BASE[n].unit, f"raw record (torn spikes kept): {_BASE[n].description}",
              integer=_BASE[n].integer, uncertainty=_BASE[n].uncertainty)
    for n in RAW_OF
)

#: metric names of report.json schema 1 that are gone -> what replaces them (for error text)
RENAMED: dict[str, str] = {
    "update_rate_fit": "update_rate (the phase-connected fit is the headline update rate)",
    "update_rate_fit_stderr": "the standard error of update_rate (report.json "
                              "metrics.update_rate.stderr, summary.csv update_rate_stderr)",
    "update_rate_mode": "actual_update_rate (the paper's payload / (24 x repeats))",
    "beat_stderr": "the standard error of beat (report.json metrics.beat.stderr, summary.csv "
                   "beat_stderr)",
}

METRICS: dict[str, MetricDef] = {m.name: m for m in _DEFS}


def metric(name: str) -> MetricDef:
    """The definition of ``name``; KeyError when unknown."""
    return METRICS[name]


#: what a registry ``uncertainty`` text starts with when the number is exact, not an
#: estimate, or has no uncertainty computed by design
NOT_ESTIMATED = ("exact", "prediction", "a test statistic", "none computed")


def stated_uncertainty(name: str) -> str:
    """A short word for a metric of a run that has no :class:`~benchctl.report.model.Uncertainty`:
    its registry text up to the first colon when it is exact, a prediction, a statistic or has
    none by design (``exact``, ``prediction``, …), else ``none computed``."""
    text = METRICS[name].uncertainty
    return text.split(":")[0] if text.startswith(NOT_ESTIMATED) else "none computed"


def renamed_hint(name: str) -> str:
    """`` (renamed: use …)`` for a metric name that report.json schema 1 had, else ""."""
    return f" (renamed: use {RENAMED[name]})" if name in RENAMED else ""


def unit_of(name: str) -> str:
    """Unit text of a metric ("" for counts and for names outside the registry)."""
    m = METRICS.get(name)
    return m.unit if m else ""
