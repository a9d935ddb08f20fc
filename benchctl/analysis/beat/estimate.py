"""The beat and the sensor update rate from the torn-event series (reads slower than ~2 per update).

Model. Reads (frames) at f_r, sensor updates at f_u, x = f_u / f_r updates per read. Frame k
latches DATAx0 at the read phase φ_k = frac(φ₀ + k·x) of the update period; it is *torn* when
an update lands between the two byte latches (``pair`` mode), i.e. when φ_k lies in a narrow
window W (width w = latch offset × f_u, ≈ 0.025 at 3200 Hz) and the two values straddle a
byte boundary (random). The torn frame indices k_j are a random thinning of {k : φ_k ∈ W}.

Beat. The read phase returns to W at the frequency f_r·d(x), d(x) = |x − round(x)| — the
distance of f_u to the nearest multiple of f_r: **beat = |f_u − k·f_r|, k = round(f_u/f_r)**
(:func:`benchctl.bench.timing.beat_hz`; = |f_r − f_u| only for k = 1, = f_u for k = 0).

Statistic. R(y) = |Σ_j e^{2πi k_j y}| / N (N events): the concentration of the fold phases
frac(k_j·y). For the fold y = d(x) all phases fall in one cluster of width w, so
R ≈ sin(πw)/(πw); the torn series also has lines of the same height at every harmonic
y_n = d(n·x) — the fold at y_n packs the same events into a cluster n times wider, so
1 − R(y_n) ≈ n²·(1 − R(y₁)) for any set of events: **the fundamental is the most concentrated
fold** (not the highest PSD bin: those are equal to a fraction of a dB, the origin of the old
mirror/harmonic errors). Significance uses C(y), the same sum with the series mean removed
(the DTFT of the mean-removed 0/1 series, free of leakage from 0 Hz).

Method (:func:`estimate_torn_beat`):

1. Coarse: FFT of the mean-removed 0/1 series over the first K_c ≤ 2²² frames, zero-padded ×2;
   Rayleigh z = N·C². Only folds y ≥ 8/K_c allowed by the nominal-ODR window (f_u ∈
   ``odr_window`` × nominal ODR, i.e. some x = m ± y in it) are candidates: the local maxima
   with z ≥ 0.3 × the largest (at most 48).
2. Each candidate's y is refined by maximising R (golden section within ±1 padded bin, on at
   most 4000 events thinned evenly over K_c). The winner has the narrowest cluster: the
   smallest median |r − median r| of the wrapped phases r (n × larger at the n-th harmonic;
   unlike 1 − R hardly moved by spurious torn reads), ties → larger R. Significance:
   N_c·C² ≥ ln(trials / α), trials = allowed bins / 2. ``fundamental ambiguous`` when the
   runner-up's width is below 1.5 × the winner's (a true second harmonic gives 2×), or when all
   torn reads lie g·m frames apart (g > 1: the folds y + j/g are indistinguishable) and another
   of them is in the window; ``more coherent line outside the ODR window`` when a line outside
   is 1.5 × narrower (the window is then likely wrong).
3. Precise y: phase-connected least squares on all events, spans growing ×4: residual phases
   r_j = wrap(k_j·y − centre), outliers |r − median| > max(0.02, 5 × 1.48 MAD) dropped, fit
   r = a + δ·(k − k̄), y −= δ. ``beat_hz = f_r·y``, standard error from the residual scatter;
   the cluster extent for step 4 from :func:`benchctl.analysis.beat.stats.cluster_extent`.
4. Alias: the candidates x = m ± y inside the window. One → k = m and the sign (f_u = f_r·(m ± y))
   from the window. Several on both sides of f_r (near synchronism) → the neighbour test
   (:func:`torn_neighbour_share`): with f_u < f_r a torn read shares its low byte's update
   with the clean read before it and its high byte's with the clean read after it, always;
   with f_u > f_r only by coincidence (level p from consecutive clean reads). With a agreeing
   of n ≥ 8 comparisons: a/n ≥ 0.9 and P(Bin(n, p) ≥ a) < 10⁻⁴ → f_u < f_r;
   P(Bin(n, 0.9) ≤ a) < 10⁻⁴ → f_u > f_r. Otherwise the update rate is ambiguous (``update_rate_hz``
   None, the candidates listed); the beat is not: it is f_r·y for every candidate.

Regimes: ``oversampled`` (k = 0: ≥ 2 reads per update; f_u = beat), ``repeat`` (f_u < k·f_r:
the slip drops one update per beat period — for k = 1 a sample repeats), ``skip``
(f_u > k·f_r: one extra update is skipped per beat period). All rates in Hz.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.stats import binom

from benchctl.analysis._base import DEFAULT_CHUNK, Result, SampleSource
from benchctl.analysis.beat.stats import (
    coarse_spectrum,
    coherence,
    fold_width,
    golden_max,
    phase_fit,
    strongest_peaks,
)

COARSE_MAX_FRAMES = 1 << 22
COARSE_TARGET_EVENTS = 16_000
REFINE_MAX_EVENTS = 4_000
MIN_CYCLES = 8.0
FULL_MAX_EVENTS = 4_000_000
AMBIGUOUS_RATIO = 1.5
SIGN_MAX_EVENTS = 20_000
SIGN_ALPHA = 1e-4


@dataclass(frozen=True)
class BeatEstimate(Result):
    """Torn-event beat. Rates in Hz; ``fraction`` = beat / frame rate (the fold y, 0…0.5].

    ``found``: a significant line was found in the nominal-ODR window; ``ambiguous``: the
    fundamental is not certain (then ``beat_hz`` is the most coherent candidate, not to be
    trusted — consumers report None — and no alias or update rate is given); ``alias_order``
    k = round(f_u/f_r) and ``regime`` (``oversampled``/``repeat``/``skip``) are None when the
    alias is not resolved;
    ``update_rate_hz`` = f_r·(k ± fraction) when the sign is resolved (``sign_source``:
    ``window`` or ``neighbours``); ``coherence`` R at the fold, ``fold_width`` the robust cluster
    width (cycles, :func:`benchctl.analysis.beat.stats.fold_width`), ``harmonic_coherence`` R at
    2y, 3y;
    ``z``/``z_threshold`` the Rayleigh statistic N_c·C² and its significance level;
    ``odr_window_hz``: the update rates allowed by the nominal ODR; ``competing_beats_hz``:
    other candidate lines (most coherent first) with ``competing_coherence``;
    ``alias_update_rates_hz``: the update rates f_r·(m ± y) the window admits;
    ``neighbour_share``: byte agreement of torn reads with clean neighbours (sign test, or None);
    ``flags`` short warnings, ``reason`` one sentence.
    """

    found: bool
    ambiguous: bool
    beat_hz: float | None
    beat_stderr_hz: float | None
    fraction: float | None
    alias_order: int | None
    regime: str | None
    update_rate_hz: float | None
    update_rate_stderr_hz: float | None
    sign_source: str | None
    coherence: float | None
    fold_width: float | None
    harmonic_coherence: tuple[float, float] | None
    z: float | None
    z_threshold: float | None
    n_events: int
    n_frames: int
    frame_rate_hz: float
    odr_window_hz: tuple[float, float] | None
    competing_beats_hz: tuple[float, ...]
    competing_coherence: tuple[float, ...]
    alias_update_rates_hz: tuple[float, ...]
    neighbour_share: float | None
    flags: tuple[str, ...]
    reason: str


def allowed_folds(x_lo: float, x_hi: float) -> list[tuple[float, float]]:
    """Folds y ∈ [0, 0.5] for which some x = m ± y (m ≥ 0 integer) lies in [x_lo, x_hi]."""
    out: list[tuple[float, float]] = []
    for m in range(max(0, math.floor(x_lo) - 1), math.ceil(x_hi) + 2):
        a, b = max(x_lo - m, -0.5), min(x_hi - m, 0.5)
        if a > b:
            continue
        if a >= 0:
            out.append((a, b))
        elif b <= 0:
            out.append((-b, -a))
        else:
            out.append((0.0, max(-a, b)))
    out.sort()
    merged: list[tuple[float, float]] = []
    for a, b in out:
        if merged and a <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(merged[-1][1], b))
        else:
            merged.append((a, b))
    return merged


def alias_candidates(y: float, x_lo: float, x_hi: float) -> list[tuple[int, int]]:
    """(m, sign) with x = m + sign·y in [x_lo, x_hi], x > 0 (sign +1 only for y ≈ 0 or 0.5)."""
    out: list[tuple[int, int]] = []
    for m in range(max(0, math.floor(x_lo) - 1), math.ceil(x_hi) + 2):
        for s in ((1,) if y < 1e-12 or y > 0.5 - 1e-12 else (1, -1)):
            x = m + s * y
            if x > 0 and x_lo <= x <= x_hi:
                out.append((m, s))
    return out


def torn_neighbour_share(
    samples: SampleSource, torn_idx: np.ndarray, y: float, centre: float, r_lo: float,
    r_hi: float, max_events: int = SIGN_MAX_EVENTS, chunk: int = DEFAULT_CHUNK,
) -> tuple[float | None, int, float | None]:
    """Byte agreement of torn reads with their clean neighbours (the sign test).

    A frame is *clean* when its fold phase frac(k·y) lies outside the torn cluster
    [centre + r_lo, centre + r_hi] widened by half of min(its width, y): it read one update
    in both bytes. Only torn reads inside the cluster are compared (spurious ones are not).
    When f_u < f_r the read before a straddle latched DATAx0 of the same update
    (``(n, n)`` then ``(n, n+1)``) and the read after it DATAx1 of the same update
    (``(m, m+1)`` then ``(m+1, m+1)``): those bytes agree always; when f_u > f_r the
    neighbours read other updates and agree by coincidence only. Returns (share of agreeing
    bytes — low byte with a clean predecessor, high byte with a clean successor —, number of
    comparisons, the same share over pairs of consecutive clean frames = coincidence level),
    from the frames up to the ``max_events``-th torn read.
    """
    ev = torn_idx[:max_events]
    if ev.size == 0:
        return None, 0, None
    stop = min(len(samples), int(ev[-1]) + 2)
    vals = np.concatenate([np.asarray(samples[a : min(stop, a + chunk)]).astype(np.int64)
                           for a in range(0, stop, chunk)])
    width = r_hi - r_lo
    margin = 0.5 * min(width, y) + 1e-12
    d = np.mod(np.arange(stop) * y - centre - r_lo + margin, 1.0)
    clean = d > width + 2 * margin
    clean[ev[ev < stop]] = False
    ev = ev[(d[ev] >= margin) & (d[ev] <= margin + width)]  # torn reads inside the cluster
    agree = total = ref_agree = ref_total = 0
    for off, mask in ((-1, 0xFF), (1, 0xFF00)):
        j = ev + off
        ok = (j >= 0) & (j < stop)
        kk, jj = ev[ok], j[ok]
        sel = clean[jj]
        agree += int(np.count_nonzero((vals[kk[sel]] & mask) == (vals[jj[sel]] & mask)))
        total += int(np.count_nonzero(sel))
        both = clean[1:] & clean[:-1]
        ref_agree += int(np.count_nonzero(both & ((vals[1:] & mask) == (vals[:-1] & mask))))
        ref_total += int(np.count_nonzero(both))
    share = agree / total if total else None
    return share, total, (ref_agree / ref_total if ref_total else None)


def _not_found(reason: str, n_events: int, n_frames: int, f_r: float,
               window: tuple[float, float] | None, flags: tuple[str, ...] = ()) -> BeatEstimate:
    return BeatEstimate(
        found=False, ambiguous=False, beat_hz=None, beat_stderr_hz=None, fraction=None,
        alias_order=None, regime=None, update_rate_hz=None, update_rate_stderr_hz=None,
        sign_source=None, coherence=None, fold_width=None, harmonic_coherence=None, z=None,
        z_threshold=None,
        n_events=n_events, n_frames=n_frames, frame_rate_hz=f_r, odr_window_hz=window,
        competing_beats_hz=(), competing_coherence=(), alias_update_rates_hz=(),
        neighbour_share=None, flags=flags, reason=reason,
    )


def _resolve_sign(
    y: float, cands: list[tuple[int, int]], samples: SampleSource | None,
    torn_idx: np.ndarray, cluster: tuple[float, float, float], chunk: int,
) -> tuple[tuple[int, int] | None, float | None, str]:
    """Pick the alias among ``cands`` by the neighbour test: ((m, sign) or None, share, why)."""
    below = [x < 1.0 for x in (m + s * y for m, s in cands)]
    if samples is None:
        return None, None, "no samples for the neighbour test"
    if all(below) or not any(below):
        return None, None, "the candidates are on the same side of the frame rate"
    share, n, ref = torn_neighbour_share(samples, torn_idx, y, *cluster, chunk=chunk)
    if share is None or ref is None or n < 8:
        return None, share, f"too few clean neighbours of torn reads ({n})"
    agree = round(share * n)
    if share >= 0.9 and binom.sf(agree - 1, n, ref) < SIGN_ALPHA:
        pick = [c for c, b in zip(cands, below, strict=True) if b]
    elif binom.cdf(agree, n, 0.9) < SIGN_ALPHA:
        pick = [c for c, b in zip(cands, below, strict=True) if not b]
    else:
        pick = []
    if len(pick) == 1:
        return pick[0], share, "neighbours"
    return None, share, (f"neighbour test undecided: {share:.3f} of {n} bytes agree, "
                         f"{ref:.3f} by coincidence")


def estimate_torn_beat(
    torn_idx: np.ndarray,
    n_frames: int,
    frame_rate_hz: float,
    *,
    nominal_odr_hz: float | None = None,
    odr_window: tuple[float, float] = (0.9, 1.1),
    samples: SampleSource | None = None,
    min_events: int = 20,
    alpha: float = 1e-3,
    chunk: int = DEFAULT_CHUNK,
) -> BeatEstimate:
    """Beat (Hz) and update rate from sorted torn frame indices ``torn_idx`` of ``n_frames``
    frames at ``frame_rate_hz`` (module docstring). ``nominal_odr_hz``: the configured ODR (Hz;
    the alias window is ``odr_window`` × it); ``samples``: the LSB record (for the repeat sign
    test); ``alpha``: false-alarm probability of the line search."""
    k_all = np.unique(np.asarray(torn_idx, dtype=np.int64))
    k_all = k_all[(k_all >= 0) & (k_all < n_frames)]
    n_ev, f_r = int(k_all.size), float(frame_rate_hz)
    lo_f, hi_f = odr_window
    window = (lo_f * nominal_odr_hz, hi_f * nominal_odr_hz) if nominal_odr_hz else None
    if n_ev < min_events:
        return _not_found(f"{n_ev} torn reads (< {min_events}): no torn-event beat", n_ev,
                          n_frames, f_r, window)
    need = COARSE_TARGET_EVENTS * n_frames / n_ev
    span = int(min(n_frames, COARSE_MAX_FRAMES, max(1 << 16, 1 << math.ceil(math.log2(need)))))
    kc = k_all[: int(np.searchsorted(k_all, span))]
    if kc.size < min_events:
        span = int(min(n_frames, COARSE_MAX_FRAMES))
        kc = k_all[: int(np.searchsorted(k_all, span))]
    grid, z = coarse_spectrum(kc, span)
    step = grid[1]
    base = (grid >= MIN_CYCLES / span) & (grid <= 0.5)
    if window is not None:
        x_lo, x_hi = window[0] / f_r, window[1] / f_r
        inside = np.zeros(grid.size, dtype=bool)
        for a, b in allowed_folds(x_lo, x_hi):
            inside |= (grid >= a - step) & (grid <= b + step)
        mask_in, mask_out = base & inside, base & ~inside
    else:
        mask_in, mask_out = base, np.zeros(grid.size, dtype=bool)
    cand = strongest_peaks(z, mask_in)
    if cand.size == 0:
        return _not_found("no torn-event line in the nominal-ODR window", n_ev, n_frames, f_r,
                          window)
    kr = kc[:: max(1, -(-kc.size // REFINE_MAX_EVENTS))]  # thinned: same span, same folds
    y_c, c_c = golden_max(kr, grid[cand] - step, grid[cand] + step)
    w_c = fold_width(kr, y_c)
    order = np.lexsort((-c_c, w_c))  # narrowest cluster first, then most coherent
    y_c, c_c, w_c = y_c[order], c_c[order], w_c[order]
    y0, c0, w0 = float(y_c[0]), float(c_c[0]), float(w_c[0])
    z0 = kc.size * float(coherence(kc, np.array([y0]), span)[0]) ** 2
    z_thr = math.log(max(2.0, mask_in.sum() / 2.0) / alpha)
    flags: list[str] = []
    if z0 < z_thr:
        return _not_found(
            f"no significant torn-event line (z = {z0:.1f} < {z_thr:.1f})", n_ev, n_frames, f_r,
            window, ("not significant",))
    distinct = np.abs(y_c - y0) > 2.0 / span
    comp_y, comp_c, comp_w = y_c[distinct], c_c[distinct], w_c[distinct]
    ambiguous = False
    text = ""
    if comp_w.size and comp_w[0] < AMBIGUOUS_RATIO * w0 + 1e-12:
        ambiguous = True
        flags.append("fundamental ambiguous")
        text = (f"; lines at {f_r * y0:.4g} and {f_r * comp_y[0]:.4g} Hz fold the torn reads "
                f"about equally tightly (width {w0:.3g}, {comp_w[0]:.3g} cycles)")
    g = int(np.gcd.reduce(np.diff(k_all))) if n_ev > 1 else 0
    if g > 1:  # every torn read on one residue class mod g: folds y + j/g give the same phases
        eq = np.mod(y0 + np.arange(1, g) / g, 1.0)
        eq = np.minimum(eq, 1.0 - eq)
        ok = np.zeros(eq.size, dtype=bool)
        for a, b in (allowed_folds(window[0] / f_r, window[1] / f_r) if window else [(0, .5)]):
            ok |= (eq >= a) & (eq <= b)
        n_eq = int(np.count_nonzero(ok & (np.abs(eq - y0) > 2.0 / span)))
        if n_eq:
            ambiguous = True
            flags.append("fundamental ambiguous")
            text += (f"; every torn read is {g}·m frames from the first: {n_eq + 1} beats in the "
                     f"window fit them equally")
    out = strongest_peaks(z, mask_out)[:16]
    if out.size:
        yo = golden_max(kr, grid[out] - step, grid[out] + step)[0]
        wo = fold_width(kr, yo)
        j = int(np.argmin(wo))
        if wo[j] * AMBIGUOUS_RATIO < w0:
            ambiguous = True
            flags.append("more coherent line outside the ODR window")
            text += (f"; the line at {f_r * yo[j]:.4g} Hz outside the nominal-ODR window folds "
                     f"the torn reads more tightly (width {wo[j]:.3g} < {w0:.3g} cycles)")
    stride = max(1, -(-n_ev // FULL_MAX_EVENTS))
    y, y_err, centre, r_lo, r_hi = phase_fit(k_all[::stride], y0, span, n_frames)
    y = float(np.mod(y, 1.0))
    if y > 0.5:  # folded the other way: frac(k(1 - y)) = -frac(k y)
        y, centre, r_lo, r_hi = 1.0 - y, -centre, -r_hi, -r_lo
    cluster = (centre, r_lo, r_hi)
    harm = coherence(kr, np.array([2.0 * y, 3.0 * y]))
    beat, beat_err = f_r * y, f_r * y_err
    alias: tuple[int, int] | None = None
    sign_src: str | None = None
    share: float | None = None
    rates: tuple[float, ...] = ()
    cands: list[tuple[int, int]] = []
    if window is not None:
        tol = 2.0 / span
        cands = alias_candidates(y, window[0] / f_r - tol, window[1] / f_r + tol)
        rates = tuple(f_r * (m + s * y) for m, s in cands)
        if ambiguous:
            pass  # no alias for an uncertain fundamental
        elif len(cands) == 1:
            alias, sign_src = cands[0], "window"
        elif not cands:
            flags.append("outside the ODR window")
            text += "; no alias of the beat lies in the nominal-ODR window"
        else:
            alias, share, why = _resolve_sign(y, cands, samples, k_all, cluster, chunk)
            if alias is not None:
                sign_src = why
            else:
                flags.append("alias ambiguous")
                text += ("; update rate ambiguous: " + " or ".join(f"{r:.6g}" for r in rates)
                         + f" Hz ({why})")
    else:
        flags.append("no nominal ODR")
        text += "; no nominal ODR given: alias and update rate not resolved"
    k_ord: int | None = None
    regime: str | None = None
    f_u = f_u_err = None
    if alias is not None:
        m, s = alias
        k_ord = m
        regime = "oversampled" if m == 0 else ("repeat" if s < 0 else "skip")
        f_u, f_u_err = f_r * (m + s * y), beat_err
    elif cands and not ambiguous and len({m for m, _ in cands}) == 1:
        k_ord = cands[0][0]
    head = "ambiguous torn-event beat" if ambiguous else "torn-event beat"
    reason = f"{head} {beat:.6g} Hz ({y * 100:.3g} % of the frame rate)" + text
    return BeatEstimate(
        found=True, ambiguous=ambiguous, beat_hz=beat, beat_stderr_hz=beat_err, fraction=y,
        alias_order=k_ord, regime=regime, update_rate_hz=f_u, update_rate_stderr_hz=f_u_err,
        sign_source=sign_src, coherence=c0, fold_width=w0,
        harmonic_coherence=(float(harm[0]), float(harm[1])),
        z=float(z0), z_threshold=float(z_thr), n_events=n_ev, n_frames=int(n_frames),
        frame_rate_hz=f_r, odr_window_hz=window,
        competing_beats_hz=tuple(float(f_r * v) for v in comp_y[:5]),
        competing_coherence=tuple(float(v) for v in comp_c[:5]),
        alias_update_rates_hz=rates, neighbour_share=share, flags=tuple(flags),
        reason=reason,
    )
