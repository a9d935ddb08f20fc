"""The whole analysis as two pure functions: arrays (or chunked sources) in, one typed result out.

* :func:`analyze_samples` — any 1-D recording (external CSV column, other sensors): PSD, noise
  density, lines and comb, overlapping Allan deviation, IEEE 952 and bench-model fits.
* :func:`analyze_run` — a bench run (int16 LSB samples at the MCU frame rate plus the MCU
  counters): everything above, plus repeat counts, effective update rate (MCU counters and host
  time), the change-instant update-rate estimator, torn reads and the measured beat.

Beat = |f_update − k·f_frame|, k = round(f_update/f_frame) (:func:`benchctl.bench.timing.beat_hz`):
from the change-instant update-rate estimate when reads oversample (≥ 2 frames per update),
else from the torn-event series (:func:`benchctl.analysis.beat.estimate.estimate_torn_beat`, alias
resolved with the *nominal* ODR), else the comb spacing of the sample PSD. It is compared with
the predicted beat (``beat_agrees``). Runs are analysed twice when torn reads exist: repaired
(``recording``, the default) and raw (``recording_raw``, torn spikes kept).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, Literal

from benchctl.analysis._base import Result, SampleSource
from benchctl.analysis.allan.deviation import AllanResult, allan
from benchctl.analysis.beat.estimate import BeatEstimate, estimate_torn_beat
from benchctl.analysis.beat.select import select_beat
from benchctl.analysis.beat.torn import (
    RepairedSource,
    TornEventSource,
    TornReads,
    detect_torn,
    torn_indices,
)
from benchctl.analysis.comb.detect import fundamental_note, spectra_peak_interval
from benchctl.analysis.comb.expect import run_comb_check
from benchctl.analysis.comb.lines import Comb, Lines, find_lines
from benchctl.analysis.filtered import FilteredAnalysis, analyse_filters
from benchctl.analysis.fit.ieee952 import BenchPolyFit, fit_bench_poly, fit_ieee952
from benchctl.analysis.fit.model import Ieee952Fit
from benchctl.analysis.mismatch.run import RunReferral, refer_run
from benchctl.analysis.rate.headline import (
    headline_update_rate,
    mean_repeats_note,
    mean_repeats_rate_stderr_hz,
)
from benchctl.analysis.rate.repeats import (
    RepeatStats,
    change_indices,
    effective_update_rate_hz,
    host_payload_bits_per_s,
    mcu_payload_bits_per_s,
    repeat_stats_from_histogram,
)
from benchctl.analysis.rate.update_rate import UpdateRateEstimate, estimate_update_rate
from benchctl.analysis.settings import AnalysisSettings
from benchctl.analysis.spectrum.density import noise_density
from benchctl.analysis.spectrum.shared import RecordSpectra
from benchctl.analysis.spectrum.welch import Psd, welch_psd

MAX_CHANGES_KEPT = 4_000_000
#: two-sided level of ``RecordingAnalysis.noise_density_ci_ug_rthz``
DENSITY_CONFIDENCE = 0.683


@dataclass(frozen=True)
class RecordingAnalysis(Result):
    """Spectral and Allan analysis of one record. ``rate_hz``: sample rate used (Hz);
    ``scale_g_per_unit``: g per input unit; ``density_band_hz`` band of the noise density;
    ``noise_density_ci_ug_rthz`` its 68.3 % interval (low, high) in µg/√Hz and
    ``noise_density_dof`` its equivalent degrees of freedom (None: not computed);
    ``fit``/``bench_fit`` are ``None`` when the τ range holds too few points (``fit_error``);
    ``notes``: caveats of the record's analysis, one sentence each."""

    n_samples: int
    rate_hz: float
    unit: str
    scale_g_per_unit: float
    psd: Psd
    density_band_hz: tuple[float, float]
    noise_density_ug_rthz: float
    lines: Lines
    comb: Comb
    allan: AllanResult
    fit: Ieee952Fit | None
    bench_fit: BenchPolyFit | None
    fit_error: str | None
    settings: dict[str, Any]
    #: each filter of ``settings.filters`` and the analysis of its output
    #: (:mod:`benchctl.analysis.filtered`)
    filtered: tuple[FilteredAnalysis, ...] = ()
    noise_density_ci_ug_rthz: tuple[float, float] | None = None
    noise_density_dof: float | None = None
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class RunAnalysis(Result):
    """A bench run. Rates in Hz, payload in bit/s. ``frame_rate_hz`` from the MCU counters
    (FRAMES × TICKHZ / TICKS); ``*_host`` from host chunk arrival times (None without them).
    ``effective_update_hz_*``: the bench's formula bits/s ÷ (24 × repeats) with the integer
    repeat count (``_mode``) or the cluster mean (``_mean``).

    ``recording``: the record analysed (torn reads repaired unless ``repair_torn`` is off);
    ``recording_raw``: the raw record (torn spikes kept) — the same object when both are equal
    (no torn reads, or no repair), None with ``analyse_raw`` off. ``torn_psd``/``torn_lines``:
    spectrum of the 0/1 torn-event train when the update rate is not observable from repeats
    (for display; its lines sit at every harmonic of the beat, folded). ``torn_beat``: the
    torn-event beat estimator's full result.
    Beat = |f_update − k·f_frame| (``beat_alias_order`` k, ``beat_regime``), ``beat_source``
    ``"update-rate estimate"``, ``"torn-events"`` or ``"signal"``; None when not measured or
    ambiguous (``beat_ambiguous``). ``update_rate_beat_hz`` = f_frame·(k ± beat/f_frame) from the
    torn events (sign resolved), also when reads are slower than updates. ``beat_agrees``:
    measured vs ``beat_predicted_hz`` within the tolerance (None: nothing to compare);
    ``notes``: one sentence per remark (disagreements, ambiguities, cross-checks).
    ``comb_expected_hz``: the spacing a read-synchronous comb has in the sample PSD
    (:mod:`benchctl.analysis.comb.expect`; = the beat only when reads do not oversample);
    ``comb_agrees``: the detected comb is at it; ``comb_read_synchronous``: at it or following
    from it by a fold or a small ratio (both None without a comb or an update rate).
    ``update_rate_hz`` ± ``update_rate_stderr_hz``: the headline update rate
    (:mod:`benchctl.analysis.rate.headline`; ``update_rate_source`` ``"change instants"`` or
    ``"torn events"``, all None when not measured); ``effective_update_hz_mean_stderr``: the
    standard error of ``effective_update_hz_mean`` (a note when that differs from the
    headline). ``referral``: the record's noise terms and band density referred to the sensor
    (:func:`benchctl.analysis.mismatch.run.refer_run`; None without a read mode or a fit).
    """

    recording: RecordingAnalysis
    recording_raw: RecordingAnalysis | None
    frame_rate_hz: float
    frame_rate_host_hz: float | None
    payload_bits_per_s: float
    payload_bits_per_s_host: float | None
    repeats: RepeatStats
    effective_update_hz_mode: float | None
    effective_update_hz_mean: float | None
    effective_update_hz_mode_host: float | None
    effective_update_hz_mean_host: float | None
    update_rate: UpdateRateEstimate
    torn: TornReads
    torn_psd: Psd | None
    torn_lines: Lines | None
    torn_beat: BeatEstimate
    beat_hz: float | None
    beat_stderr_hz: float | None
    beat_source: str | None
    beat_alias_order: int | None
    beat_regime: str | None
    beat_ambiguous: bool
    update_rate_beat_hz: float | None
    update_rate_beat_stderr_hz: float | None
    beat_predicted_hz: float | None
    beat_predicted_alias_order: int | None
    beat_agrees: bool | None
    update_rate_predicted_hz: float | None
    nominal_odr_hz: float | None
    notes: tuple[str, ...]
    comb_expected_hz: float | None = None
    comb_agrees: bool | None = None
    comb_read_synchronous: bool | None = None
    update_rate_hz: float | None = None
    update_rate_stderr_hz: float | None = None
    update_rate_source: str | None = None
    effective_update_hz_mean_stderr: float | None = None
    referral: RunReferral | None = None


def _band(settings: AnalysisSettings, signal_nyquist_hz: float) -> tuple[float, float]:
    if settings.density_band_hz is not None:
        return settings.density_band_hz
    lo, hi = settings.density_band_fraction
    return lo * signal_nyquist_hz, hi * signal_nyquist_hz


def _lines_and_comb(psd: Psd, spectra: RecordSpectra, s: AnalysisSettings) -> tuple[Lines, Comb]:
    """Lines of the analysis PSD (for display) and the beat comb of the *sample* PSD, searched
    on a PSD whose resolution suits the smallest spacing (:func:`spectra_peak_interval`: taken
    from the record's ``spectra``, so it is the analysis PSD itself when the segment lengths
    agree)."""
    lines = find_lines(psd, s.peak_prominence_db, s.peak_median_window_bins, max_lines=s.max_lines)
    comb = spectra_peak_interval(
        spectra, min_spacing_hz=s.comb_min_spacing_hz, max_spacing_hz=s.comb_max_spacing_hz,
        bins_per_spacing=s.comb_bins_per_spacing, min_segments=s.comb_min_segments,
        max_nperseg=s.comb_max_nperseg, alpha=s.comb_alpha, min_teeth=s.comb_min_teeth,
        max_teeth=s.comb_max_teeth,
    )
    return lines, comb


def _fit_tau_min(fit_min_tau_s: float | None, s: AnalysisSettings) -> float | None:
    """Lower τ limit (s) of the fits and of the noise mixture behind the Allan intervals (held
    samples of oversampled reads are no power-law noise), None for none."""
    return max(x for x in (fit_min_tau_s, s.fit_min_tau_s, 0.0) if x is not None) or None


def _recording(
    source: SampleSource,
    rate_hz: float,
    scale: float,
    unit: str,
    s: AnalysisSettings,
    signal_nyquist_hz: float,
    fit_min_tau_s: float | None,
) -> RecordingAnalysis:
    # every PSD of this record (analysis, comb, finer comb) comes from one RecordSpectra: each
    # segment length once, the record's mean once
    spectra = RecordSpectra(source, rate_hz, scale=scale, overlap=s.overlap, chunk=s.chunk_samples)
    psd = spectra.psd(s.nperseg)
    band = _band(s, signal_nyquist_hz)
    nd = noise_density(psd, band, confidence=DENSITY_CONFIDENCE, line_alpha=s.density_line_alpha)
    lines, comb = _lines_and_comb(psd, spectra, s)
    av: AllanResult = allan(
        source, rate_hz, scale=scale, grid=s.tau_grid, per_decade=s.tau_per_decade,
        cap_fraction=s.tau_cap_fraction, confidence=s.confidence, backend=s.allan_backend,
        chunk=s.chunk_samples, composition_tau_min_s=_fit_tau_min(fit_min_tau_s, s),
    )
    lo = _fit_tau_min(fit_min_tau_s, s)
    fit: Ieee952Fit | None = None
    bench: BenchPolyFit | None = None
    err: str | None = None
    try:
        fit = fit_ieee952(av, terms=s.fit_terms, tau_min_s=lo, tau_max_s=s.fit_max_tau_s)
        bench = fit_bench_poly(av, tau_min_s=lo, tau_max_s=s.fit_max_tau_s)
    except ValueError as exc:
        err = str(exc)
    return RecordingAnalysis(
        n_samples=len(source), rate_hz=float(rate_hz), unit=unit, scale_g_per_unit=scale,
        psd=psd, density_band_hz=(float(band[0]), float(band[1])),
        noise_density_ug_rthz=nd.value_ug_rthz, lines=lines, comb=comb, allan=av, fit=fit,
        bench_fit=bench, fit_error=err, settings=s.model_dump(mode="json"),
        noise_density_ci_ug_rthz=nd.ci_ug_rthz, noise_density_dof=nd.dof,
        notes=tuple(n for n in (psd.segment_note(), *nd.notes, fundamental_note(comb)) if n),
    )


def analyze_samples(
    samples: SampleSource,
    rate_hz: float,
    *,
    unit: Literal["g", "LSB"] = "g",
    lsb_per_g: float | None = None,
    settings: AnalysisSettings | None = None,
) -> RecordingAnalysis:
    """Analyse an external 1-D recording sampled at ``rate_hz`` (Hz).

    ``unit="g"``: samples in g; ``unit="LSB"``: integer counts, ``lsb_per_g`` required.
    """
    s = settings or AnalysisSettings()
    if rate_hz <= 0:
        raise ValueError(f"rate must be positive, got {rate_hz!r} Hz")
    if unit == "LSB":
        if not lsb_per_g or lsb_per_g <= 0:
            raise ValueError("unit LSB needs a positive lsb_per_g scale")
        scale = 1.0 / lsb_per_g
    elif unit == "g":
        scale = 1.0
    else:
        raise ValueError(f"unit {unit!r} not allowed (g, LSB)")
    rec = _recording(samples, rate_hz, scale, unit, s, rate_hz / 2.0, None)
    return _with_filters(rec, samples, s, rate_hz / 2.0)


def _with_filters(rec: RecordingAnalysis, source: SampleSource, s: AnalysisSettings,
                  signal_nyquist_hz: float) -> RecordingAnalysis:
    """``rec`` with its filtered analyses (none without ``s.filters``)."""
    if not s.filters:
        return rec

    def analyse(samples_g: Any, settings: AnalysisSettings, tau_min: float | None) -> Any:
        # each filter's output is another record: its PSDs are its own
        return _recording(samples_g, rec.rate_hz, 1.0, "g", settings, signal_nyquist_hz,
                          tau_min)

    return replace(rec, filtered=analyse_filters(rec, source, s, analyse))


def analyze_run(
    samples_lsb: SampleSource,
    *,
    lsb_per_g: float,
    frames: int,
    ticks: int,
    tick_hz: float,
    host_chunk_times_s: Sequence[float] | None = None,
    host_chunk_frames: Sequence[int] | None = None,
    beat_predicted_hz: float | None = None,
    update_rate_predicted_hz: float | None = None,
    nominal_odr_hz: float | None = None,
    settings: AnalysisSettings | None = None,
    read_mode: Literal["pair", "burst"] | None = None,
    pair_latch_offset_s: float = 0.0,
) -> RunAnalysis:
    """Analyse one bench run: int16 LSB samples at the MCU frame rate and the MCU counters.

    ``frames``/``ticks``/``tick_hz``: the END/STAT counters (frame rate = frames·tick_hz/ticks);
    ``host_chunk_*``: arrival time (s) and frame count of each received chunk (optional);
    ``*_predicted_hz``: from :func:`benchctl.bench.timing.predict` (reported next to
    measurements, compared with the measured beat); ``nominal_odr_hz``: the configured ODR (Hz,
    not the calibrated clock) that resolves the torn-event beat's alias; ``read_mode`` and
    ``pair_latch_offset_s`` (s, pair mode's DATAx1 delay): for ``RunAnalysis.referral``.
    """
    s = settings or AnalysisSettings()
    n = len(samples_lsb)
    bits = mcu_payload_bits_per_s(frames, ticks, tick_hz)
    f_frame = bits / 24.0
    bits_host = None
    if host_chunk_times_s is not None and host_chunk_frames is not None:
        bits_host = host_payload_bits_per_s(host_chunk_times_s, host_chunk_frames)
    torn_idx = torn_indices(samples_lsb, s.chunk_samples)
    changes, _, (lengths, counts) = change_indices(
        samples_lsb, s.chunk_samples, max_keep=MAX_CHANGES_KEPT, torn_idx=torn_idx
    )
    reps = repeat_stats_from_histogram(lengths, counts, n)
    est = estimate_update_rate(changes, reps.mean_repeats, f_frame)
    del changes

    def eff(b: float | None, r: float | None) -> float | None:
        return effective_update_rate_hz(b, r) if b and r and r >= 2 else None

    tb = estimate_torn_beat(
        torn_idx, n, f_frame, nominal_odr_hz=nominal_odr_hz, odr_window=s.beat_odr_window,
        samples=samples_lsb, min_events=s.torn_comb_min_events, alpha=s.beat_alpha,
        chunk=s.chunk_samples,
    )
    f_upd = est.update_rate_hz if est.observable else tb.update_rate_hz
    if f_upd is None and update_rate_predicted_hz:
        f_upd = update_rate_predicted_hz
    nyq = min(f_frame, f_upd) / 2.0 if f_upd else f_frame / 2.0
    oversampled = reps.mean_repeats is not None and reps.mean_repeats >= 2 and f_upd
    min_tau = s.fit_min_updates / f_upd if oversampled and f_upd else None
    repaired = s.repair_torn and torn_idx.size > 0
    spectral_src: SampleSource = RepairedSource(samples_lsb, torn_idx) if repaired else samples_lsb
    rec = _recording(spectral_src, f_frame, 1.0 / lsb_per_g, "LSB", s, nyq, min_tau)
    rec = _with_filters(rec, spectral_src, s, nyq)
    rec_raw: RecordingAnalysis | None = None
    if s.analyse_raw:  # its own PSDs only when torn reads were repaired: another record then
        rec_raw = (_recording(samples_lsb, f_frame, 1.0 / lsb_per_g, "LSB", s, nyq, min_tau)
                   if repaired else rec)
    torn = detect_torn(samples_lsb, f_frame, s.chunk_samples, torn_idx)
    t_psd = t_lines = None
    if not est.observable and torn.count >= s.torn_comb_min_events:  # for display only
        # a PSD of another record (the 0/1 torn-event train), not of the samples
        t_psd = welch_psd(
            TornEventSource(samples_lsb, torn_idx), f_frame, nperseg=s.nperseg, overlap=s.overlap,
            chunk=s.chunk_samples,
        )
        t_lines = find_lines(t_psd, s.peak_prominence_db, s.peak_median_window_bins,
                             max_lines=s.max_lines)
    measured_update = ((est.update_rate_hz, est.update_rate_stderr_hz)
                       if est.observable and est.update_rate_hz is not None else None)
    comb_spacing = ((rec.comb.spacing_hz, rec.comb.spacing_stderr_hz)
                    if rec.comb.found and rec.comb.spacing_hz is not None else None)
    beat = select_beat(measured_update, tb, comb_spacing, f_frame, beat_predicted_hz,
                       update_rate_predicted_hz, s, torn.count, fundamental_note(rec.comb))
    comb_hz, chk = run_comb_check(rec.comb, est, tb, f_frame, update_rate_predicted_hz, s)
    if chk is not None and chk.note:
        beat["notes"] = (*beat["notes"], chk.note)
    head, head_se, head_src = headline_update_rate(est, beat["update_rate_beat_hz"],
                                                   beat["update_rate_beat_stderr_hz"])
    mean_hz = eff(bits, reps.mean_repeats)
    mean_se = mean_repeats_rate_stderr_hz(mean_hz, reps) if mean_hz is not None else None
    rate_note = mean_repeats_note(mean_hz, mean_se, head, head_se, head_src)
    if rate_note:
        beat["notes"] = (*beat["notes"], rate_note)
    referral = None if read_mode is None else refer_run(
        rec, frame_rate_hz=f_frame, update_rate_hz=head, update_rate_stderr_hz=head_se,
        update_rate_predicted_hz=update_rate_predicted_hz, read_mode=read_mode,
        n_torn=int(torn_idx.size), torn_repaired=repaired, latch_offset_s=pair_latch_offset_s)
    return RunAnalysis(
        referral=referral,
        recording=rec,
        recording_raw=rec_raw,
        frame_rate_hz=f_frame,
        frame_rate_host_hz=bits_host / 24.0 if bits_host else None,
        payload_bits_per_s=bits,
        payload_bits_per_s_host=bits_host,
        repeats=reps,
        effective_update_hz_mode=eff(bits, reps.repeat_count),
        effective_update_hz_mean=mean_hz,
        effective_update_hz_mean_stderr=mean_se,
        effective_update_hz_mode_host=eff(bits_host, reps.repeat_count),
        effective_update_hz_mean_host=eff(bits_host, reps.mean_repeats),
        update_rate=est,
        torn=torn,
        torn_psd=t_psd,
        torn_lines=t_lines,
        torn_beat=tb,
        update_rate_predicted_hz=update_rate_predicted_hz,
        nominal_odr_hz=nominal_odr_hz,
        comb_expected_hz=comb_hz,
        comb_agrees=None if chk is None else chk.agrees,
        comb_read_synchronous=None if chk is None else chk.read_synchronous,
        update_rate_hz=head,
        update_rate_stderr_hz=head_se,
        update_rate_source=head_src,
        **beat,
    )
