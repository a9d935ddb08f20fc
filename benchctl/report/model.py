"""What the report renders: per-run results and the campaign around them (plain data).

Produced by :mod:`benchctl.report.compute.batch` (one :class:`RunReport` per run file, computed in a
worker process, so everything here pickles cheaply: arrays are already reduced to plot size),
consumed by the renderers in :mod:`benchctl.report` (HTML, JSON, CSV, terminal).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from statistics import NormalDist
from typing import Any

import numpy as np

RunStatus = str  # "complete" | "failed" | "aborted" | "unreadable"


@dataclass
class Series:
    """Arrays for one plot. Units are in the field names of the owner."""

    x: np.ndarray
    y: np.ndarray
    lo: np.ndarray | None = None
    hi: np.ndarray | None = None


#: the two-sided level of ±1σ of a normal distribution (0.683 in settings and labels)
ONE_SIGMA = 0.6826894921370859
#: kinds of :class:`Uncertainty`
UNCERTAINTY_KINDS = ("stderr", "interval", "bound", "range", "upper_bound")


@dataclass(frozen=True)
class Uncertainty:
    """How well one metric value is known (every number in the metric's unit).

    ``kind``: ``"stderr"`` — value ± ``stderr``, a 1σ standard error; ``"interval"`` — the
    two-sided ``confidence`` interval ``low``…``high`` (0.683: the 1σ-equivalent one, may be
    asymmetric); ``"bound"`` — limits ``low``…``high`` the value cannot leave by construction
    (not a statistical interval); ``"range"`` — the values ``low``…``high`` the data cannot
    tell from this one (a grid's points, not a statistical interval); ``"upper_bound"`` — no
    value, only ``upper_bound`` (a fit term the data do not support). ``supported``: fit terms
    only; ``dof``: degrees of freedom behind the interval (None: not stated)."""

    kind: str
    stderr: float | None = None
    low: float | None = None
    high: float | None = None
    confidence: float | None = None
    upper_bound: float | None = None
    supported: bool | None = None
    dof: float | None = None

    def sigma(self) -> float | None:
        """The 1σ-equivalent standard error: ``stderr``, else half the interval over the
        normal quantile of its confidence (a 68.3 % interval, the ±1σ one: its half-width);
        None for bounds and ranges (they are not statistical)."""
        if self.kind == "stderr":
            return self.stderr
        if self.kind != "interval" or self.low is None or self.high is None:
            return None
        level = self.confidence or ONE_SIGMA
        z = 1.0 if abs(level - ONE_SIGMA) < 1e-3 else NormalDist().inv_cdf(0.5 + level / 2)
        return (self.high - self.low) / 2 / z


@dataclass
class FitTerm:
    """One IEEE 952 noise term (µg-based ``unit``): ``value`` with its 1σ interval
    ``low``…``high`` when the data support it, else ``value`` None and ``upper_bound``."""

    name: str
    value: float | None
    unit: str
    low: float | None = None
    high: float | None = None
    upper_bound: float | None = None
    supported: bool = True


@dataclass
class RunReport:
    """Everything the report shows about one run file."""

    path: str
    run_id: str
    index: int
    status: RunStatus
    error: str | None = None
    settings: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, float | int | None] = field(default_factory=dict)
    #: how well each metric is known (metric name -> Uncertainty; absent: none computed)
    uncertainty: dict[str, Uncertainty] = field(default_factory=dict)
    #: one line on whether re-decoding the raw bytes reproduced the stored samples
    raw_check: str = ""
    raw_matches: bool | None = None
    #: remarks of the analysis (e.g. why a quantity is not observable), one sentence each
    notes: list[str] = field(default_factory=list)
    #: notes that qualify particular numbers (metric name -> note texts, each also in
    #: ``notes``), e.g. "the model does not describe the data" for the fit terms: shown at
    #: the number and never moved to the campaign's notes
    caveats: dict[str, list[str]] = field(default_factory=dict)
    #: time-series excerpt: x = time in s, y = acceleration in g
    excerpt: Series | None = None
    #: the torn reads inside the excerpt (times in s, as its x), for marking them
    excerpt_torn_s: list[float] = field(default_factory=list)
    #: amplitude spectral density: x = frequency in Hz, y = µg/√Hz
    psd: Series | None = None
    peaks_hz: list[float] = field(default_factory=list)
    #: Allan deviation: x = tau in s, y = µg, lo/hi = confidence interval in µg
    adev: Series | None = None
    #: fitted Allan-deviation models evaluated at adev.x (label -> µg)
    adev_fits: dict[str, np.ndarray] = field(default_factory=dict)
    fit_terms: list[FitTerm] = field(default_factory=list)
    #: noise-reduction filters: before/after rows
    #: (:func:`benchctl.report.compute.outcome.filter_rows`)
    filters: list[dict[str, Any]] = field(default_factory=list)
    #: analysis settings actually used (validated model dumped to a dict)
    analysis_settings: dict[str, Any] = field(default_factory=dict)
    #: bench profile as stored with the run (BenchConfig dump), for predictions
    bench: dict[str, Any] = field(default_factory=dict)
    #: every curve at full resolution (name -> Curve, :mod:`benchctl.report.compute.curves`):
    #: exported to curves.h5 and by ``benchctl export``
    curves: dict[str, Any] = field(default_factory=dict)
    #: the run's plots as inline SVG, rendered in the worker process (kind -> svg text)
    svgs: dict[str, str] = field(default_factory=dict)
    campaign_name: str = ""
    campaign_text: str = ""
    versions: dict[str, str] = field(default_factory=dict)
    #: the experiment's metadata stored in the run file (key -> text or number)
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """True when the run was captured completely and analysed."""
        return self.status == "complete" and self.error is None

    def error_bar(self, metric: str) -> tuple[float, float]:
        """(below, above) the metric's value of its uncertainty (1σ standard error, interval
        or bound), in the metric's unit, for error bars; (0, 0) without one."""
        v, u = self.metrics.get(metric), self.uncertainty.get(metric)
        if v is None or u is None:
            return 0.0, 0.0
        if u.kind == "stderr" and u.stderr is not None:
            return u.stderr, u.stderr
        if u.low is not None and u.high is not None:
            return max(float(v) - u.low, 0.0), max(u.high - float(v), 0.0)
        return 0.0, 0.0


@dataclass(frozen=True)
class ExpectationResult:
    """One campaign expectation judged on one run (units: the metric's; ``measured`` None:
    not computed, which fails). ``tolerance`` is the allowed |difference| in the metric's unit
    (the larger of the absolute tolerance and ``tolerance_pct`` of ``expected``)."""

    index: int
    run_id: str
    metric: str
    unit: str
    expected: float
    measured: float | None
    difference: float | None
    difference_pct: float | None
    tolerance: float
    tolerance_pct: float | None
    ok: bool
    #: position of the expectation in the campaign's ``expect:`` list
    position: int = 0
    #: how well ``measured`` is known (the run's uncertainty of the metric; None: none)
    measured_uncertainty: Uncertainty | None = None


@dataclass(frozen=True)
class ModeEvidence:
    """What the analysed runs of one read mode show."""

    read_mode: str
    runs: int
    with_sample_comb: int  # combs at (or following from) the read-synchronous spacing
    median_torn_per_frame: float | None
    with_other_comb: int = 0  # combs not related to the read rate (not counted as evidence)


@dataclass(frozen=True)
class MechanismVerdict:
    """``verdict`` (one of :data:`benchctl.report.compute.mechanism.VERDICTS`), the evidence
    per read mode and why, in words."""

    verdict: str
    modes: list[ModeEvidence] = field(default_factory=list)
    reasons: list[str] = field(default_factory=list)

    def line(self) -> str:
        """One line for terminals and logs."""
        return f"comb mechanism: {self.verdict} ({'; '.join(self.reasons)})"


@dataclass(frozen=True)
class MismatchPoint:
    """One run's k′/k of one quantity against its read/update ratio f_r/f_u (± 1σ).
    ``as_sampled``/``referred``: the metric over the configured truth, each as (value, low,
    high) of its interval (None: no value); ``label`` names the run (axis, read mode)."""

    quantity: str
    run_index: int
    ratio: float
    ratio_stderr: float | None
    as_sampled: tuple[float, float | None, float | None] | None
    referred: tuple[float, float | None, float | None] | None
    label: str


@dataclass(frozen=True)
class MismatchCurve:
    """The mismatch law's expected k′/k (per quantity) over ``ratio`` f_r/f_u, for the setup
    ``label`` names (one ODR, its fit τ range and density band, burst reads)."""

    label: str
    ratio: np.ndarray
    k_ratio: dict[str, np.ndarray]


@dataclass
class MismatchCampaign:
    """The mismatch campaign's figure data (:mod:`benchctl.report.compute.mismatch.campaign`):
    points per run and quantity, the law's curves, what the truth is (``truth``) and notes."""

    quantities: tuple[str, ...]
    points: list[MismatchPoint]
    curves: list[MismatchCurve]
    truth: str
    notes: list[str] = field(default_factory=list)


@dataclass
class CampaignReport:
    """All runs of one results directory plus what the report needs to label them."""

    results_dir: str
    campaign_name: str
    runs: list[RunReport]
    analysis_settings: dict[str, Any]
    versions: dict[str, str]
    generated_utc: str
    campaign_path: str | None = None
    #: the run selection the report covers (``--only``/``-k``; None: every run)
    selection: dict[str, Any] | None = None
    #: what a report with a selection, ``--set`` or ``--filter`` is a variant of (id, options,
    #: text, of, parent_report: :func:`benchctl.report.service.variant_of`); None: the
    #: campaign's default report
    variant: dict[str, Any] | None = None
    #: where the data came from: bench, firmware, capture times, software, hosts, metadata,
    #: analysis settings' sources (:func:`benchctl.report.compute.provenance.provenance`)
    provenance: dict[str, Any] = field(default_factory=dict)
    #: the campaign's ``expect:`` judged per matching run (:mod:`benchctl.report.compute.expect`)
    expectations: list[ExpectationResult] = field(default_factory=list)
    #: which mechanism makes the comb (:mod:`benchctl.report.compute.mechanism`; None: not judged)
    mechanism: MechanismVerdict | None = None
    #: the filter before/after table across runs (:mod:`benchctl.report.compute.filters_campaign`)
    filters_campaign: list[dict[str, Any]] = field(default_factory=list)
    #: notes about the campaign as a whole: the campaign copy's provenance, and run notes
    #: that every analysed run had (:mod:`benchctl.report.compute.notes`), once
    notes: list[str] = field(default_factory=list)
    #: the result cache's lookups (:meth:`benchctl.report.compute.cache.store.ResultCache.
    #: summary`; None: not used, ``--no-cache``); not part of the report files
    cache: dict[str, Any] | None = None
    #: the read/update mismatch figure's data (None: the campaign does not span the ratio)
    mismatch: MismatchCampaign | None = None
    #: SHA-256 of everything the report's files follow from (run files, campaign copy,
    #: options, code: :func:`benchctl.report.compute.cache.report_entry.inputs_digest`);
    #: None when a file could not be hashed
    inputs_sha256: str | None = None
    #: the report-level key written into report.json (``cache_key``: the inputs and the output
    #: folder, :func:`benchctl.report.compute.cache.report_entry.report_key`) and the SHA-256
    #: of the other files written with it (``files_sha256``), set when the files are written
    cache_key: str | None = None
    files_sha256: dict[str, str] = field(default_factory=dict)
    #: the waterfall's data (None: fewer than 3 analysed runs with an ASD)
    waterfall: Waterfall | None = None
    #: comb spacing vs achieved baud and its measured/predicted ratios (None: not a baud sweep)
    comb_sweep: CombSweep | None = None

    @property
    def good_runs(self) -> list[RunReport]:
        return [r for r in self.runs if r.ok]

    @property
    def bad_runs(self) -> list[RunReport]:
        return [r for r in self.runs if not r.ok]


@dataclass(frozen=True)
class WaterfallRow:
    """One run's row of the waterfall: its ASD (µg/√Hz) on the figure's frequency bins (NaN:
    no data there), the swept ``value`` it is sorted by, and the predicted comb teeth (Hz,
    multiples of ``spacing_hz``, the run's ``spacing_metric``; empty when not drawn)."""

    run_index: int
    value: Any
    asd_ug_rthz: np.ndarray
    spacing_hz: float | None
    spacing_metric: str | None
    teeth_hz: np.ndarray


@dataclass
class Waterfall:
    """The campaign waterfall (:mod:`benchctl.report.compute.figures.waterfall`): rows sorted
    by the swept setting ``param`` (None: by run index), ASD bins edged by ``f_edges_hz``."""

    param: str | None
    f_edges_hz: np.ndarray
    rows: list[WaterfallRow]
    notes: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class CombPoint:
    """One run in the comb-spacing figure: measured spacing (Hz, ``measured_metric``) at its
    achieved baud (bit/s) with its 1σ (below, above); ``ratio`` = measured / ``predicted``
    (the run's ``predicted_metric``) with its 1σ (None: no ratio)."""

    run_index: int
    group: str
    baud: float
    measured: float
    measured_metric: str
    measured_err: tuple[float, float]
    predicted: float | None
    predicted_metric: str | None
    ratio: float | None
    ratio_err: float | None


@dataclass(frozen=True)
class CombCurve:
    """The bench profile's prediction for one setup (``group``) over achieved baud (bit/s):
    the beat (Hz) and, where it differs, the read-synchronous comb spacing (Hz)."""

    group: str
    baud: np.ndarray
    beat_hz: np.ndarray
    comb_spacing_hz: np.ndarray | None


@dataclass
class CombSweep:
    """Comb spacing vs achieved baud with the measured/predicted ratio per run
    (:mod:`benchctl.report.compute.figures.comb_sweep`)."""

    points: list[CombPoint]
    curves: list[CombCurve]
    notes: list[str] = field(default_factory=list)
