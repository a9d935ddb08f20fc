"""Beat-comb detector on a PSD: lines at k·Δ from 0 Hz, harmonic count with a calibrated null.

A beat comb (USART read rate against the sensor's update rate) puts lines at ``k·Δ``, k = 1, 2, …
with the origin at 0 Hz. :func:`detect_comb` searches the PSD for such a comb directly:

1. **Whitening.** The floor is a running median of the PSD (``floor_window_bins`` bins, mirrored at
   0 Hz), recomputed twice with the bins ≥ the 10⁻³ tail (and ±2 neighbours) replaced by the
   floor, so comb teeth do not lift it. Under the line-free null a Welch bin divided by the mean
   floor is Gamma-distributed with mean 1 and shape ``a = ν/2``; ν (equivalent χ² degrees of
   freedom) is the smaller of the Welch value for the window, segment count and overlap and the
   value matching the 10 %/50 % quantile ratio of the whitened bins (robust to lines, catches
   non-Gaussian or non-stationary noise), reduced for the floor's own scatter. ``r = PSD/floor``.
2. **Teeth.** Five tooth levels: ``r`` above the Gamma quantile of per-bin tail probability
   10⁻², 10⁻³, 10⁻⁴, 10⁻⁶, 10⁻⁹. Tooth k of a trial Δ is the largest ``r`` within ±1 bin of
   ``k·Δ``; under the null it reaches a level with probability ≤ 3 × that tail.
3. **Search.** Δ runs over a grid (bins) from ``min_spacing_hz`` to ``max_spacing_hz`` fine enough
   that the last tooth searched (at most ``max_teeth``) moves by ≤ 1 bin per step. For each Δ,
   level and prefix of harmonics 1…M the count n of teeth gives the binomial tail
   ``p₁ = P(Bin(M, 3·tail) ≥ n)``, counted without the two strongest teeth (an isolated line, or a
   tone and its harmonic, are certain "teeth"); the global ``P₁`` multiplies p₁ by the effective
   number of (Δ, M, level) cells, ``(2/3)·(grid size)·levels`` (cells one tooth window wide at
   dyadic M: the look-elsewhere over all Δ; Monte-Carlo checked conservative).
4. **Line-set null.** Isolated unrelated lines are certain "teeth", so the best candidates
   (refitted: least squares ``k·Δ`` through 0 on parabola-refined tooth positions) are also
   tested against *uniformly placed lines*: with ``L`` peaks of that level in ``[Δ/2, (M+½)Δ]``
   and n of them within ±tol (0.5 or 0.2 bin) of ``k·Δ``, ``p₂ = P(Bin(L, 2·tol/Δ) ≥ n)`` × the
   distinguishable Δ cells ``(M+½)·Δ/(2·tol)·ln(Δmax/Δmin)`` × levels × 2 tolerances. The comb's
   p-value is ``max(P₁, P₂)``; a comb is *found* when it is ≤ ``alpha`` with ≥ ``min_teeth``
   teeth.
5. **Fundamental.** The fundamental is the largest Δ such that the significant lines sit at
   integer multiples of Δ. If all teeth are multiples of m (2…6), Δ → m·Δ. Then, once, Δ → Δ/m
   (the best m in 2…5) when the positions ``j·Δ/m`` (j not a multiple of m) hold *comparable*
   power — local maxima within ``SUB_COMPARABLE_DB`` of the stronger neighbouring tooth, not on
   the mirror comb ``fs − h·Δ`` — significant at ``SUB_ALPHA``/4: the sub-fundamental ``Δ/m``
   itself, or at least half as many new teeth at the comb's level as the comb has. So even-only
   ``{1, 2, 4, 6, …}·Δ`` → Δ, while ``{2, 4, 6, …}·Δ`` is the comb 2Δ and weak sub-structure
   (aliasing, modulation) only raises the flag "fundamental ambiguous".

Frequencies in Hz, PSD in g²/Hz, prominences in dB above the mean noise floor.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from scipy.stats import t as student_t

from benchctl.analysis._base import DEFAULT_CHUNK, SampleSource
from benchctl.analysis.comb.lines import Comb
from benchctl.analysis.comb.null import LEVEL_TAILS, SUB_ALPHA, gamma_isf, whiten
from benchctl.analysis.comb.psd import comb_nperseg, fine_nperseg
from benchctl.analysis.comb.search import Candidate, SearchContext, first_stage, spacing_grid
from benchctl.analysis.spectrum.shared import RecordSpectra
from benchctl.analysis.spectrum.welch import Psd

#: sub-spacings Δ/m examined for the fundamental, m = 2 … MAX_SUB
MAX_SUB = 5
#: the shortest sub-spacing whose positions are examined, PSD bins (teeth ±1 bin apart)
SUB_MIN_BINS = 4.0


def detect_comb(
    psd: Psd,
    *,
    min_spacing_hz: float | None = None,
    max_spacing_hz: float | None = None,
    alpha: float = 0.01,
    min_teeth: int = 4,
    max_teeth: int = 64,
    min_bins_per_spacing: float = 8.0,
    floor_window_bins: int = 151,
    f_max_hz: float | None = None,
    max_candidates: int = 24,
) -> Comb:
    """Beat comb ``k·Δ`` (from 0 Hz) in ``psd`` (g²/Hz); see the module docstring.

    ``min_spacing_hz``/``max_spacing_hz``: search range (Hz); defaults ``min_bins_per_spacing``
    PSD bins and (band top)/``min_teeth``; spacings below 4 bins are never searched. ``alpha``:
    largest p-value (line-free and line-set nulls, look-elsewhere included) of a found comb;
    ``min_teeth``: fewest teeth; ``max_teeth``: harmonics searched per Δ; ``f_max_hz``: top of
    the band (default: the bin below Nyquist). Returns a :class:`~benchctl.analysis.comb.lines.Comb`
    with ``method="harmonic"``; ``members`` are the PSD bin indices of the teeth.
    """
    res = psd.resolution_hz
    try:
        w = whiten(psd, floor_window_bins, f_max_hz)
    except ValueError:
        return Comb(
            False, None, None, None, None, 0, 0, np.zeros(0, dtype=np.int64), method="harmonic",
            p_value=1.0, log10_p_value=0.0, resolution_hz=res, psd_nperseg=psd.nperseg,
            psd_n_segments=psd.n_segments, flags=("PSD too short",),
        )
    d_min = max(4.0, (min_spacing_hz / res) if min_spacing_hz else min_bins_per_spacing)
    d_max_band = (w.hi - 1) / max(2, min_teeth)
    d_max = min(d_max_band, (max_spacing_hz / res) if max_spacing_hz else d_max_band)
    flags: list[str] = []
    nu = 2.0 * w.a
    if nu < 6.0:
        flags.append("few averaged segments")
    base = dict(
        method="harmonic", resolution_hz=res, dof=nu, psd_nperseg=psd.nperseg,
        psd_n_segments=psd.n_segments, search_range_hz=(d_min * res, d_max * res),
    )
    if d_max <= d_min:
        return Comb(
            False, None, None, None, None, 0, 0, np.zeros(0, dtype=np.int64),
            p_value=1.0, log10_p_value=0.0, flags=(*flags, "empty search range"), **base,
        )
    k_max = int(max(min_teeth, max_teeth))
    grid = spacing_grid(d_min, d_max, w.hi - 1, k_max)
    # effective trials: per level, Δ cells one tooth window (3 bins) wide at the top tooth M, for
    # dyadic M ≤ max_teeth: Σ_M M/3 ≈ (2/3)·K per unit Δ, i.e. (2/3)·(grid size); Monte-Carlo
    # checked conservative (docs/analysis/comb.md)
    log10_trials1 = math.log10(max(1.0, 2.0 / 3.0 * grid.size * len(LEVEL_TAILS)))
    ctx = SearchContext(w, d_min, d_max, k_max, min_teeth, log10_trials1, psd.nperseg)
    best, best2 = first_stage(w.code, grid, k_max, min_teeth, ctx.tables)
    # candidates: best trial spacings, each evaluated once (a spacing within one bin at its top
    # tooth of an evaluated start or result is skipped)
    order = np.argsort(best, kind="stable")
    seen: list[tuple[float, float]] = []  # (spacing, tolerance), bins
    cands: list[Candidate] = []
    n_eval = 0
    for g in order:
        if best[g] + log10_trials1 >= 0.0 or len(cands) >= max_candidates:
            break
        if n_eval >= 2 * max_candidates:
            break
        d = float(grid[g])
        if any(abs(d - c) <= tol for c, tol in seen):
            continue
        cand = ctx.evaluate(d)
        n_eval += 1
        if cand is None:
            seen.append((d, 1.0 / min(k_max, (w.hi - 1) / d)))
            continue
        tol = 3.0 / max(2, int(cand.k[-1]))
        seen.extend([(d, tol), (cand.delta, tol)])
        if not any(abs(cand.delta - c.delta) <= tol for c in cands):
            cands.append(cand)
    good = [c for c in cands if c.k.size >= min_teeth]
    if not good:
        few = float(best2.min(initial=0.0)) + log10_trials1 < math.log10(alpha)
        more = ["too few teeth"] if few or cands else []
        top = min(cands, key=lambda c: c.log10_p) if cands else None
        return Comb(
            False, None, None, None, None, int(top.k.size) if top else 0,
            int(ctx.peaks.size), np.zeros(0, dtype=np.int64),
            p_value=1.0 if top is None else 10.0 ** top.log10_p,
            log10_p_value=0.0 if top is None else top.log10_p,
            candidate_spacing_hz=None if top is None else top.delta * res,
            flags=(*flags, *more, "not significant"), **base,
        )
    win = min(good, key=lambda c: (c.log10_p, -c.delta))
    detection_log10_p = win.log10_p
    # fundamental: multiples first (all teeth at multiples of m), then sub-spacings
    for mult in range(6, 1, -1):
        if win.k.size >= min_teeth and np.all(win.k % mult == 0) and win.delta * mult <= d_max:
            up = ctx.evaluate(win.delta * mult, [win.level])
            if up is not None and up.k.size >= min(min_teeth, win.k.size):
                win = up
                break
    # one sub-spacing step at most (the comparison is with the comb's own teeth): the m with
    # the most significant comparable power at j·Δ/m
    ambiguous = False
    limit = math.log10(SUB_ALPHA / 4.0)
    subs = []
    tested = 1
    for mult in range(2, MAX_SUB + 1):
        if win.delta / mult < SUB_MIN_BINS:  # a targeted test, below the search's floor too
            break
        tested = mult
        s, s_weak, k_new, p_new = ctx.sub_teeth(win, mult)
        if s <= limit and k_new.size:
            subs.append((s, mult, k_new, p_new))
        elif s <= limit + 2.0 or s_weak <= limit:
            ambiguous = True
    sub_tested = win.delta / tested * res if tested >= 2 else None
    if subs:
        _s, mult, k_new, p_new = min(subs, key=lambda t: t[0])
        win = _adopt_sub(ctx, win, mult, k_new, p_new)
    if _unresolved(win.delta, d_min):
        flags.append("fundamental unresolved")
    # another comb, not harmonically related, about as significant
    for c in good:
        other = int(np.sum(~ctx.on_comb(win, c.fbin, 2.0)))
        if other >= min_teeth and c.log10_p <= min(math.log10(alpha), detection_log10_p * 0.5):
            ambiguous = True
    if ambiguous:
        flags.append("fundamental ambiguous")
    found = detection_log10_p <= math.log10(alpha)
    if not found:
        flags.append("not significant")
    delta = win.delta
    if delta < min_bins_per_spacing:
        flags.append("spacing at the resolution limit")
    if delta <= d_min * 1.01 or delta >= d_max * 0.99:
        flags.append("spacing at the search edge")
    if win.m >= k_max and win.k[-1] >= k_max - 1:
        flags.append("teeth capped")
    kf = win.k.astype(float)
    f_hz = win.fbin * res
    spacing = float(np.dot(kf, f_hz) / np.dot(kf, kf))
    stderr = spacing_stderr_hz(kf, f_hz - kf * spacing, res)
    coh = float(abs(np.mean(np.exp(2j * np.pi * f_hz / spacing))))
    prom = 10.0 * np.log10(w.r[win.peak])
    return Comb(
        found=found,
        spacing_hz=spacing if found else None,
        spacing_stderr_hz=stderr if found else None,
        offset_hz=0.0 if found else None,
        coherence=coh if found else None,
        n_members=int(win.k.size),
        n_lines=int(win.n_lines),
        members=win.peak.astype(np.int64),
        p_value=10.0**detection_log10_p,
        log10_p_value=detection_log10_p,
        candidate_spacing_hz=spacing,
        n_harmonics=int(win.m),
        teeth_k=win.k.astype(np.int64),
        teeth_freq_hz=f_hz,
        teeth_prominence_db=prom,
        teeth_psd_g2_hz=np.asarray(psd.psd_g2_hz)[win.peak],
        floor_g2_hz=w.floor[win.peak],
        threshold_db=10.0 * math.log10(gamma_isf(LEVEL_TAILS[win.level - 1], w.a)),
        bins_per_spacing=spacing / res,
        flags=tuple(flags),
        sub_tested_hz=sub_tested,
        **base,
    )


def spacing_stderr_hz(k: np.ndarray, resid_hz: np.ndarray, resolution_hz: float) -> float:
    """Standard error (Hz) of the least-squares spacing Σk·f/Σk² through 0 from the teeth's
    harmonic numbers ``k`` and residuals ``resid_hz``: the HC3 (leverage-corrected sandwich)
    variance Σ k²·r²/(1 − h)² / (Σk²)², h = k²/Σk² (teeth of unequal precision, a
    misplaced weak tooth), times the Student quantile t(0.8415, n − 1) so that ± 1 standard
    error covers 68.3 % with few teeth; at least 10⁻³ resolution / √Σk² (teeth exactly on
    bins). Coverage measured in docs/analysis/comb.md."""
    kk = float(np.dot(k, k))
    n = int(k.size)
    if n < 2 or kk <= 0:
        return math.inf
    h = np.minimum(k * k / kk, 0.999)
    var = float(np.sum(k * k * resid_hz * resid_hz / (1.0 - h) ** 2)) / kk**2
    floor = 1e-3 * resolution_hz / math.sqrt(kk)
    return max(math.sqrt(var) * float(student_t.ppf(0.8415, n - 1)), floor)


def fundamental_note(comb: Comb) -> str | None:
    """One sentence when a found comb's spacing may not be its fundamental (flags
    "fundamental unresolved" or "fundamental ambiguous"), else None."""
    if not comb.found or comb.spacing_hz is None:
        return None
    floor = SUB_MIN_BINS * (comb.resolution_hz or 0.0)
    if "fundamental unresolved" in comb.flags:
        return (f"the sample-PSD comb at {comb.spacing_hz:.6g} Hz may not be its fundamental: "
                f"sub-spacings Δ/m (m ≤ {MAX_SUB}) below {floor:.3g} Hz ({SUB_MIN_BINS:g} "
                "bins of its PSD) could not be examined there nor settled on a finer PSD of "
                "the record, so its teeth may lie on a finer comb")
    if "fundamental ambiguous" in comb.flags:
        return (f"the sample-PSD comb at {comb.spacing_hz:.6g} Hz has an ambiguous "
                "fundamental: weaker power at its sub-spacings or a second comb")
    return None


def _unresolved(delta: float, d_min: float) -> bool:
    """Whether a spacing of ``delta`` bins may be a harmonic of a fundamental the search could
    not see: some Δ/m (m ≤ :data:`MAX_SUB`) too fine to examine (< :data:`SUB_MIN_BINS`) whose
    (m − 1)-th multiple lies below the searched range (``d_min``), so that no smaller multiple
    of it was there to be found instead."""
    return any(delta / m < SUB_MIN_BINS and (m - 1) * delta / m < 0.98 * d_min
               for m in range(2, MAX_SUB + 1))


def _adopt_sub(ctx: SearchContext, win: Candidate, mult: int, k_new: np.ndarray,
               p_new: np.ndarray) -> Candidate:
    """The comb at Δ/m: the old teeth (as k·m) plus the accepted new teeth."""
    k = np.concatenate((win.k * mult, k_new))
    peak = np.concatenate((win.peak, p_new))
    order = np.argsort(k)
    k, peak = k[order], peak[order]
    fb = ctx.refine(peak)
    kf = k.astype(float)
    delta = float(np.dot(kf, fb) / np.dot(kf, kf))
    return Candidate(
        delta=delta, level=win.level, m=int(k[-1]), k=k, peak=peak, fbin=fb,
        log10_p1=win.log10_p1, log10_p2=win.log10_p2, n_lines=win.n_lines,
    )


def psd_peak_interval(
    source: SampleSource,
    rate_hz: float,
    *,
    scale: float = 1.0,
    min_spacing_hz: float | None = None,
    max_spacing_hz: float | None = None,
    bins_per_spacing: float = 16.0,
    min_segments: int = 4,
    overlap: float = 0.5,
    max_nperseg: int = 1 << 17,
    chunk: int = DEFAULT_CHUNK,
    alpha: float = 0.01,
    min_teeth: int = 4,
    max_teeth: int = 64,
) -> Comb:
    """Comb spacing (the *peak interval*, Hz) of the sample PSD of ``source`` at ``rate_hz``.

    Computes :func:`comb_psd` (resolution chosen for ``min_spacing_hz``; ``None`` → the finest
    that keeps ``min_segments`` segments, searched from 8 bins) and runs :func:`detect_comb`.
    ``scale`` converts samples to g. :func:`spectra_peak_interval` does the same on a record
    whose PSDs are shared with other consumers.
    """
    spectra = RecordSpectra(source, rate_hz, scale=scale, overlap=overlap, chunk=chunk)
    return spectra_peak_interval(
        spectra, min_spacing_hz=min_spacing_hz, max_spacing_hz=max_spacing_hz,
        bins_per_spacing=bins_per_spacing, min_segments=min_segments, max_nperseg=max_nperseg,
        alpha=alpha, min_teeth=min_teeth, max_teeth=max_teeth,
    )


def spectra_peak_interval(
    spectra: RecordSpectra,
    *,
    min_spacing_hz: float | None = None,
    max_spacing_hz: float | None = None,
    bins_per_spacing: float = 16.0,
    min_segments: int = 4,
    max_nperseg: int = 1 << 17,
    alpha: float = 0.01,
    min_teeth: int = 4,
    max_teeth: int = 64,
) -> Comb:
    """:func:`psd_peak_interval` of a record's :class:`RecordSpectra` (its rate, scale,
    overlap and blocks): the comb PSD is taken from it, so it is computed once when another
    consumer asks for the same segment length (e.g. the analysis PSD)."""
    nperseg = comb_nperseg(
        len(spectra), spectra.fs_hz, min_spacing_hz, bins_per_spacing=bins_per_spacing,
        min_segments=min_segments, overlap=spectra.overlap, max_nperseg=max_nperseg,
    )
    psd = spectra.psd(nperseg)
    comb = detect_comb(
        psd, min_spacing_hz=min_spacing_hz, max_spacing_hz=max_spacing_hz, alpha=alpha,
        min_teeth=min_teeth, max_teeth=max_teeth,
    )
    if not (comb.found and comb.spacing_hz and "fundamental unresolved" in comb.flags):
        return comb
    nperseg = fine_nperseg(len(spectra), psd.nperseg)
    if nperseg < 2 * psd.nperseg:
        return comb  # the record holds no finer resolution: it stays unresolved
    # a different PSD really is needed here: ≥ 2x finer bins, to resolve sub-spacings the
    # comb PSD merges (fewer averaged segments, so it is not used for the comb itself)
    fine = spectra.psd(nperseg)
    return _finer(comb, fine, alpha=alpha, min_teeth=min_teeth, max_teeth=max_teeth)


def _finer(comb: Comb, fine: Psd, *, alpha: float, min_teeth: int, max_teeth: int) -> Comb:
    """``comb`` (flagged "fundamental unresolved") re-examined on the finer PSD ``fine``,
    searched over [Δ/(MAX_SUB + ½), 1.05·Δ] (at least 4 of its bins). A comb found there
    whose own fundamental is resolved decides: at Δ (within 3 combined standard errors or a
    quarter bin) ``comb`` is kept with the flag "fundamental checked on a finer PSD" instead
    of "fundamental unresolved" (the coarse PSD averages more segments); at another spacing
    (Δ/m, or teeth the coarse PSD merged into a wrong spacing) it replaces ``comb`` with the
    flag "fundamental from a finer PSD". No comb, or one still unresolved, leaves ``comb``
    as it is."""
    delta = float(comb.spacing_hz or 0.0)
    res = fine.resolution_hz
    got = detect_comb(
        fine, min_spacing_hz=max(SUB_MIN_BINS * res, delta / (MAX_SUB + 0.5)),
        max_spacing_hz=1.05 * delta, alpha=alpha, min_teeth=min_teeth, max_teeth=max_teeth,
    )
    if not got.found or not got.spacing_hz or "fundamental unresolved" in got.flags:
        return comb
    tol = max(3.0 * math.hypot(comb.spacing_stderr_hz or 0.0, got.spacing_stderr_hz or 0.0),
              0.25 * res)
    if abs(got.spacing_hz - delta) <= tol:  # Δ confirmed
        kept = tuple(f for f in comb.flags if f != "fundamental unresolved")
        return replace(comb, flags=(*kept, "fundamental checked on a finer PSD"),
                       sub_tested_hz=got.sub_tested_hz)
    return replace(got, flags=(*got.flags, "fundamental from a finer PSD"))
