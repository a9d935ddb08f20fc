"""``benchctl analyze FILE.csv``: a CSV column analysed like a run, plus timestamps and torn reads.

Every number comes from :mod:`benchctl.analysis`: :func:`~benchctl.analysis.analyze_samples`
(PSD, density, lines, Allan, fits), :func:`~benchctl.analysis.rate.timestamps.analyze_timestamps`
(``--time-column``: rate ± error, jitter, gaps, drift) and the torn-read rule of run files
(``--unit LSB``: :func:`~benchctl.analysis.torn_indices`, ``RepairedSource``,
:func:`~benchctl.analysis.detect_torn`). This module chooses the inputs, names the results and
words the warnings (docs/report.md). Gaps are reported, never filled: the PSD and ADEV treat the
samples as uniformly spaced at the rate used.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from benchctl.analysis import (
    RepairedSource,
    analyze_samples,
    detect_torn,
    noise_density_ug_rthz,
    torn_indices,
    welch_psd,
)
from benchctl.analysis._base import SampleSource
from benchctl.analysis.rate.timestamps import (
    DRIFT_SIGMA,
    GAP_FACTOR,
    TimestampAnalysis,
    analyze_timestamps,
)
from benchctl.errors import ConfigError
from benchctl.report.compute.analyse import EXCERPT_SAMPLES, fill_report
from benchctl.report.compute.curves import curves_to_json, recording_curves
from benchctl.report.compute.options import apply_overrides
from benchctl.report.compute.outcome import from_recording, settings_from
from benchctl.report.model import RunReport, Series
from benchctl.report.tools.csv_columns import ColumnSpec, read_columns

#: --time-unit -> seconds per unit
TIME_UNITS: dict[str, float] = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
#: fewest samples analysed (as for run files)
MIN_SAMPLES = 64
#: --rate and the fitted rate differing by more than this fraction: warning
RATE_MISMATCH = 0.01
#: raw noise density above this multiple of the repaired one: torn reads dominate (warning)
TORN_DOMINANCE = 1.5

#: fields of the timestamp section (JSON ``timestamps``, text lines): name -> unit
TIMESTAMP_UNITS: dict[str, str] = {
    "rate_fit": "Hz", "rate_fit_stderr": "Hz", "median_interval": "s", "bursty": "",
    "jitter_rms": "s", "jitter_max": "s", "gap_threshold": "s", "gaps": "",
    "missing_samples": "", "longest_gap": "s", "backwards": "", "repeated": "",
    "rate_first_half": "Hz", "rate_first_half_stderr": "Hz", "rate_second_half": "Hz",
    "rate_second_half_stderr": "Hz", "drift": "Hz", "drift_stderr": "Hz", "drift_ppm": "ppm",
    "drifting": "",
}
#: fields of the torn-read section (JSON ``torn``, text lines): name -> unit
TORN_UNITS: dict[str, str] = {
    "torn_reads": "", "torn_per_sample": "", "torn_per_s": "1/s",
    "noise_density_raw": "µg/√Hz", "noise_density_repaired": "µg/√Hz", "torn_density_ratio": "",
}


@dataclass(frozen=True)
class CsvRequest:
    """What to analyse: ``column`` in ``unit`` ("g" or "LSB" at ``lsb_per_g``), sampled at
    ``rate_hz`` (Hz) and/or timestamped by ``time_column`` (in ``time_unit``);
    ``repair_torn``: LSB only, repair torn reads before PSD and Allan."""

    column: str
    unit: str
    rate_hz: float | None = None
    lsb_per_g: float = 256.0
    time_column: str | None = None
    time_unit: str = "s"
    repair_torn: bool = True
    #: ``--set`` overrides of the default analysis settings
    sets: dict[str, Any] = field(default_factory=dict)
    #: ``--filter`` specs, appended to the settings' ``filters``
    filters: tuple[Any, ...] = ()


@dataclass(frozen=True)
class TornSummary:
    """Torn reads of an LSB column and the noise density (µg/√Hz) without and with repair."""

    count: int
    per_sample: float
    per_s: float
    density_raw_ug_rthz: float
    density_repaired_ug_rthz: float
    repaired: bool

    @property
    def ratio(self) -> float:
        """Raw / repaired noise density (1 when both are 0)."""
        raw, fixed = self.density_raw_ug_rthz, self.density_repaired_ug_rthz
        return raw / fixed if fixed > 0 else (1.0 if raw == 0 else float("inf"))


@dataclass
class CsvAnalysis:
    """The run-like report of a CSV column plus its timestamp and torn-read sections."""

    report: RunReport
    rate_hz: float
    rate_source: str  # "--rate" | "timestamps"
    timestamps: TimestampAnalysis | None = None
    torn: TornSummary | None = None
    warnings: list[str] = field(default_factory=list)


def analyse_csv(path: Path, req: CsvRequest) -> CsvAnalysis:
    """Read, check and analyse one CSV column (ConfigError, one line, on bad input)."""
    lsb = req.unit == "LSB"
    specs = [ColumnSpec("--column", req.column, integer=lsb,
                        allowed="integer counts with --unit LSB" if lsb else "numbers in g")]
    if req.time_column is not None:
        specs.append(ColumnSpec("--time-column", req.time_column, relative=True,
                                allowed=f"numbers in {req.time_unit}, see --time-unit"))
    cols = read_columns(path, specs, min_rows=MIN_SAMPLES)
    values = cols[0]
    ts = None
    if req.time_column is not None:
        try:
            ts = analyze_timestamps(cols[1] * TIME_UNITS[req.time_unit])
        except ValueError as exc:
            raise ConfigError(f"{path}: --time-column {req.time_column!r}: {exc}") from None
    rate = req.rate_hz if req.rate_hz is not None else ts.fit.rate_hz if ts else None
    if rate is None:
        raise ConfigError(f"{path}: CSV input needs --rate or --time-column")
    out = CsvAnalysis(report=_base(path, req, rate, values.size, ts is not None), rate_hz=rate,
                      rate_source="--rate" if req.rate_hz is not None else "timestamps",
                      timestamps=ts)
    s = apply_overrides(settings_from({}), req.sets, req.filters)
    out.report.analysis_settings = s.model_dump(mode="json")
    source: SampleSource = values
    if lsb:
        counts = values.astype(np.int64)
        idx = torn_indices(counts, s.chunk_samples)
        torn = detect_torn(counts, rate, s.chunk_samples, idx)
        repaired: SampleSource = RepairedSource(counts, idx) if idx.size else counts
        source = repaired if req.repair_torn else counts
        out.report.metrics["torn_reads"] = torn.count
    try:
        rec = analyze_samples(source, rate, unit="LSB" if lsb else "g",
                              lsb_per_g=req.lsb_per_g if lsb else None, settings=s)
        if lsb:
            d = rec.noise_density_ug_rthz
            d_other = d  # no torn reads: raw = repaired
            if idx.size:
                psd = welch_psd(counts if req.repair_torn else repaired, rate,
                                scale=1.0 / req.lsb_per_g, nperseg=s.nperseg, overlap=s.overlap,
                                chunk=s.chunk_samples)
                d_other = noise_density_ug_rthz(psd, rec.density_band_hz)
            raw, fixed = (d_other, d) if req.repair_torn else (d, d_other)
            out.torn = TornSummary(torn.count, torn.per_frame, float(torn.per_s or 0.0), raw,
                                   fixed, repaired=req.repair_torn)
    except ValueError as exc:
        raise ConfigError(f"{path}: cannot analyse column {req.column!r}: {exc}") from None
    fill_report(out.report, from_recording(rec))
    out.report.curves = recording_curves(rec)
    scale = 1.0 / req.lsb_per_g if lsb else 1.0
    n = min(EXCERPT_SAMPLES, values.size)
    out.report.excerpt = Series(np.arange(n) / rate, values[:n] * scale)
    out.warnings = warnings_for(out, req)
    return out


def _base(path: Path, req: CsvRequest, rate: float, n: int, timed: bool) -> RunReport:
    """The report skeleton: identity, settings, sample count and duration (n / rate, s)."""
    settings: dict[str, Any] = {"column": req.column, "unit": req.unit, "rate_hz": rate,
                                "rate_source": "--rate" if req.rate_hz is not None
                                else "timestamps"}
    if timed:
        settings |= {"time_column": req.time_column, "time_unit": req.time_unit}
    if req.unit == "LSB":
        settings |= {"lsb_per_g": req.lsb_per_g, "repair_torn": req.repair_torn}
    report = RunReport(path=str(path), run_id=path.stem, index=0, status="complete",
                       settings=settings)
    how = f", fitted to {req.time_column!r}" if req.rate_hz is None else ""
    report.raw_check = f"CSV column {req.column!r}: {n} samples at {rate:.7g} Hz{how} ({req.unit})"
    report.metrics["frames"] = n
    report.metrics["duration"] = n / rate
    return report


def warnings_for(a: CsvAnalysis, req: CsvRequest) -> list[str]:
    """One line per problem a person should know about (thresholds: docs/report.md)."""
    out: list[str] = []
    ts, col = a.timestamps, req.time_column
    if ts is not None:
        f = ts.fit
        if req.rate_hz is not None and abs(req.rate_hz / f.rate_hz - 1) > RATE_MISMATCH:
            out.append(f"--rate {req.rate_hz:g} Hz differs from the rate fitted to {col!r}, "
                       f"{_pm(f.rate_hz, f.rate_stderr_hz)} Hz, by "
                       f"{(req.rate_hz / f.rate_hz - 1) * 100:+.2f} % (more than "
                       f"{RATE_MISMATCH * 100:g} %); the analysis uses --rate")
        uniform = f"PSD and ADEV assume uniform sampling at {a.rate_hz:.7g} Hz"
        if ts.bursty:
            gaps = (f"; {_gaps_text(ts)}" if ts.gap_count else "")
            out.append(f"timestamps {col!r} come in bursts or are coarser than the sample "
                       f"period (median interval {ts.median_interval_s * 1e3:.4g} ms, fitted "
                       f"period {f.period_s * 1e3:.4g} ms): host arrival times, not sample "
                       f"instants; dropped samples cannot be counted{gaps}; {uniform}")
        elif ts.gap_count:
            out.append(f"timestamps {col!r} have {_gaps_text(ts)}: about "
                       f"{_n(ts.missing_samples or 0, 'sample')} missing, not filled; {uniform}")
        if ts.backwards:
            out.append(f"timestamps {col!r} go backwards {_n(ts.backwards, 'time')} "
                       "(non-monotonic); the rate fit uses the sample order")
        if ts.drifting:
            h1, h2 = ts.first_half, ts.second_half
            z = abs(ts.drift_hz) / ts.drift_stderr_hz if ts.drift_stderr_hz else float("inf")
            out.append(f"sample rate drifts: first half {_pm(h1.rate_hz, h1.rate_stderr_hz)} Hz, "
                       f"second half {_pm(h2.rate_hz, h2.rate_stderr_hz)} Hz "
                       f"({ts.drift_ppm:+.4g} ppm, {z:.3g} standard errors, more than "
                       f"{DRIFT_SIGMA:g}); {uniform}")
    t = a.torn
    if t is not None and t.count and t.ratio > TORN_DOMINANCE:
        what = ("repaired before PSD and ADEV" if t.repaired
                else "kept (--no-repair-torn): noise_density and ADEV include them")
        out.append(f"torn reads dominate the raw noise density: {t.density_raw_ug_rthz:.4g} "
                   f"µg/√Hz raw vs {t.density_repaired_ug_rthz:.4g} µg/√Hz repaired "
                   f"({t.ratio:.3g}×, more than {TORN_DOMINANCE:g}×); {t.count} torn reads "
                   f"({t.per_sample * 100:.3g} % of samples) {what}")
    return out


def _n(count: int, word: str) -> str:
    """``1 gap`` / ``2 gaps``."""
    return f"{count} {word}{'' if count == 1 else 's'}"


def _gaps_text(ts: TimestampAnalysis) -> str:
    """``N gaps (intervals > 1.5 × <reference> = X ms; longest Y s)``."""
    ref = "fitted period" if ts.bursty else "median interval"
    return (f"{_n(ts.gap_count, 'gap')} (intervals > {GAP_FACTOR:g} × {ref} = "
            f"{ts.gap_threshold_s * 1e3:.4g} ms; longest {ts.longest_gap_s or 0.0:.4g} s)")


def _pm(value: float, err: float) -> str:
    """``value ± err`` with err to 2 significant digits and value to the same decimal."""
    if not err > 0:
        return f"{value:.10g} ± 0"
    dec = max(0, 1 - int(np.floor(np.log10(err))))
    return f"{value:.{dec}f} ± {err:.{dec}f}"


def timestamp_values(ts: TimestampAnalysis) -> dict[str, float | int | bool | None]:
    """The timestamp section's values by field name (units: :data:`TIMESTAMP_UNITS`)."""
    f, h1, h2 = ts.fit, ts.first_half, ts.second_half
    return {
        "rate_fit": f.rate_hz, "rate_fit_stderr": f.rate_stderr_hz,
        "median_interval": ts.median_interval_s, "bursty": ts.bursty,
        "jitter_rms": ts.jitter_rms_s, "jitter_max": ts.jitter_max_s,
        "gap_threshold": ts.gap_threshold_s, "gaps": ts.gap_count,
        "missing_samples": ts.missing_samples, "longest_gap": ts.longest_gap_s,
        "backwards": ts.backwards, "repeated": ts.repeated,
        "rate_first_half": h1.rate_hz, "rate_first_half_stderr": h1.rate_stderr_hz,
        "rate_second_half": h2.rate_hz, "rate_second_half_stderr": h2.rate_stderr_hz,
        "drift": ts.drift_hz, "drift_stderr": ts.drift_stderr_hz, "drift_ppm": ts.drift_ppm,
        "drifting": ts.drifting,
    }


def torn_values(t: TornSummary) -> dict[str, float | int]:
    """The torn-read section's values by field name (units: :data:`TORN_UNITS`)."""
    return {"torn_reads": t.count, "torn_per_sample": t.per_sample, "torn_per_s": t.per_s,
            "noise_density_raw": t.density_raw_ug_rthz,
            "noise_density_repaired": t.density_repaired_ug_rthz,
            "torn_density_ratio": t.ratio}


def csv_to_json(a: CsvAnalysis) -> dict[str, Any]:
    """``--json`` document: the run's report.json entry plus ``timestamps`` and ``torn``
    (``{name: {"value", "unit"}}`` or null) and ``warnings`` (list of lines)."""
    from benchctl.report.render.writers import json_clean, run_to_json

    doc = run_to_json(a.report)
    doc["timestamps"] = None if a.timestamps is None else {
        k: {"value": v, "unit": TIMESTAMP_UNITS[k]}
        for k, v in timestamp_values(a.timestamps).items()}
    doc["torn"] = None if a.torn is None else {
        k: {"value": v, "unit": TORN_UNITS[k]} for k, v in torn_values(a.torn).items()}
    doc["warnings"] = list(a.warnings)
    doc["curves"] = curves_to_json(a.report.curves)
    return json_clean(doc)


def print_csv(a: CsvAnalysis, stream: TextIO) -> None:
    """The run's metric lines, then ``name = value [± stderr] unit`` lines of the timestamp
    and torn sections (warnings are printed by the caller, on stderr)."""
    from benchctl.report.tables import fmt
    from benchctl.report.tools.analyze_run import print_run

    print_run(a.report, stream)
    sections = []
    if a.timestamps is not None:
        sections.append((f"timestamps {a.report.settings['time_column']!r}",
                         timestamp_values(a.timestamps), TIMESTAMP_UNITS))
    if a.torn is not None:
        sections.append(("torn reads", torn_values(a.torn), TORN_UNITS))
    for title, values, units in sections:
        print(f"{title}:", file=stream)
        for k, v in values.items():
            if k.endswith("_stderr"):
                continue
            err = values.get(f"{k}_stderr")
            unit = f" {units[k]}" if units[k] else ""
            if isinstance(v, float) and isinstance(err, float):
                text = _pm(v, err)
            elif v is None:
                text = "n/a"
            else:
                text = fmt(v)
            print(f"{k} = {text}{unit}", file=stream)
