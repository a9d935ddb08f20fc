"""The comb detector's search over trial spacings Δ (grid, tooth counts, candidates and the
sub-fundamental check); see :mod:`benchctl.analysis.comb.detect`, steps 3 and 5.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import special

from benchctl.analysis.comb.null import (
    LEVEL_TAILS,
    SUB_ALPHA,
    SUB_COMPARABLE_DB,
    TOLERANCES_BINS,
    Whitened,
    log10_binom_sf,
    log10_binom_sf_table,
    log10_gamma_sf,
)

# --------------------------------------------------------------------------- search


def spacing_grid(d_min: float, d_max: float, hi: int, k_max: int) -> np.ndarray:
    """Trial spacings (bins): the k-th tooth (k ≤ min(k_max, hi/Δ)) moves ≤ 1 bin per step."""
    d_ab = hi / k_max
    parts = []
    if d_min < d_ab:
        parts.append(np.arange(d_min, min(d_max, d_ab), 1.0 / k_max))
    start = max(d_min, d_ab)
    if start < d_max:
        n = math.ceil(math.log(d_max / start) / math.log1p(1.0 / hi)) + 1
        parts.append(start * np.exp(np.arange(n) * math.log1p(1.0 / hi)))
    g = np.concatenate(parts) if parts else np.zeros(0)
    return g[(g >= d_min) & (g <= d_max)]


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First and last index of the runs of True, runs closer than 3 bins merged."""
    d = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    if starts.size > 1:
        keep = np.concatenate(([True], starts[1:] - ends[:-1] > 3))
        starts = starts[keep]
        ends = ends[np.concatenate((keep[1:], [True]))]
    return starts, ends


def first_stage(
    code: np.ndarray, grid: np.ndarray, k_max: int, min_teeth: int, tables: list[np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """Best log10 p₁ per trial spacing with ≥ ``min_teeth`` teeth, and with ≥ 2 teeth.

    Sparse: tooth k of trial Δ is hit at a level when ``round(k·Δ)`` is within 1 bin of a bin at
    that level, i.e. ``k·Δ`` in ``[start − 1.5, end + 1.5)`` of a run of such bins; the (Δ, k)
    hits are enumerated from the runs, sorted by Δ, and each hit closes the prefix 1…k.
    """
    best = np.zeros(grid.size)
    best2 = np.zeros(grid.size)
    ks = np.arange(1, k_max + 1, dtype=float)
    width = k_max + 1
    for lev in range(1, len(tables) + 1):
        starts, ends = _runs(code >= lev)
        if starts.size == 0:
            break
        for a in range(0, starts.size, 4096):
            s0, e0 = starts[a : a + 4096], ends[a : a + 4096]
            glo = np.searchsorted(grid, (s0[:, None] - 1.5) / ks[None, :])
            ghi = np.searchsorted(grid, (e0[:, None] + 1.5) / ks[None, :])
            cnt = (ghi - glo).ravel()
            total = int(cnt.sum())
            if total == 0:
                continue
            kk = np.repeat(np.broadcast_to(np.arange(1, k_max + 1), glo.shape).ravel(), cnt)
            offs = np.cumsum(cnt) - cnt
            gg = np.repeat(glo.ravel() - offs, cnt) + np.arange(total)
            key = np.sort(gg * width + kk)
            gg, kk = key // width, key % width
            head = np.flatnonzero(np.concatenate(([True], gg[1:] != gg[:-1])))
            n = np.arange(key.size) - np.repeat(head, np.diff(np.append(head, key.size))) + 1
            lp = tables[lev - 1][kk, n]
            m1 = np.minimum.reduceat(np.where(n >= min_teeth, lp, 0.0), head)
            m2 = np.minimum.reduceat(np.where(n >= 2, lp, 0.0), head)
            g = gg[head]
            best[g] = np.minimum(best[g], m1)
            best2[g] = np.minimum(best2[g], m2)
    return best, best2


@dataclass
class Candidate:
    delta: float  # bins
    level: int
    m: int  # harmonics searched (prefix)
    k: np.ndarray  # tooth numbers (hits)
    peak: np.ndarray  # bins of the teeth
    fbin: np.ndarray  # refined tooth positions, bins
    log10_p1: float
    log10_p2: float
    n_lines: int

    @property
    def log10_p(self) -> float:
        return max(self.log10_p1, self.log10_p2)


class SearchContext:
    """Whitened PSD plus everything the per-candidate evaluation needs."""

    def __init__(
        self, w: Whitened, d_min: float, d_max: float, k_max: int, min_teeth: int,
        log10_trials1: float, nperseg: int,
    ) -> None:
        self.w = w
        self.d_min = d_min
        self.d_max = d_max
        self.k_max = k_max
        self.min_teeth = min_teeth
        self.log10_trials1 = log10_trials1
        self.n_lev = len(LEVEL_TAILS)
        self.tables = [log10_binom_sf_table(k_max, min(1.0, 3.0 * t)) for t in LEVEL_TAILS]
        r = w.r
        inner = np.arange(w.lo, w.hi + 1)
        is_peak = (r[inner] >= r[inner - 1]) & (r[inner] >= r[inner + 1]) & (w.code[inner] > 0)
        self.peaks = inner[is_peak]
        self.peak_code = w.code[self.peaks]
        self.log_r = np.log(r)
        self.cells = math.log(max(d_max / d_min, math.e))
        self.nperseg = nperseg

    def refine(self, idx: np.ndarray) -> np.ndarray:
        """Parabolic (log PSD) peak positions, bins."""
        y0, y1, y2 = self.log_r[idx - 1], self.log_r[idx], self.log_r[idx + 1]
        den = y0 - 2.0 * y1 + y2
        with np.errstate(divide="ignore", invalid="ignore"):
            shift = np.where(den < 0, 0.5 * (y0 - y2) / den, 0.0)
        return idx + np.clip(shift, -0.5, 0.5)

    def teeth(self, delta: float, k_top: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For k = 1…k_top (inside the band): tooth k, its peak bin (largest r in ±1 bin), code."""
        k = np.arange(1, k_top + 1)
        c = np.rint(k * delta).astype(np.int64)
        k, c = k[c <= self.w.hi - 1], c[c <= self.w.hi - 1]
        cand = np.stack([c - 1, c, c + 1], axis=1)
        cand = np.clip(cand, 1, self.w.r.size - 2)
        j = np.argmax(self.w.r[cand], axis=1)
        peak = cand[np.arange(k.size), j]
        return k, peak, self.w.code[peak]

    def evaluate(self, delta0: float, levels: list[int] | None = None) -> Candidate | None:
        """Best (level, prefix) comb near ``delta0`` bins after a least-squares refit."""
        best: Candidate | None = None
        for lev in levels or list(range(1, self.n_lev + 1)):
            c = self._at_level(delta0, lev)
            if c is not None and (best is None or c.log10_p < best.log10_p):
                best = c
        return best

    def _at_level(self, delta0: float, lev: int) -> Candidate | None:
        delta = delta0
        k_top = min(self.k_max, int((self.w.hi - 1) / delta))
        if k_top < 2:
            return None
        table = self.tables[lev - 1]
        for _ in range(3):
            k, peak, code = self.teeth(delta, k_top)
            hit = code >= lev
            n = np.cumsum(hit)
            ok = hit & (n >= 2)
            if not ok.any():
                return None
            lp = np.where(ok, table[k, n], 0.0)
            m = int(k[np.argmin(lp)])
            sel = hit & (k <= m)
            fb = self.refine(peak[sel])
            ks = k[sel].astype(float)
            new = float(np.dot(ks, fb) / np.dot(ks, ks))
            if not self.d_min * 0.98 <= new <= self.d_max * 1.02:
                break
            done = abs(new - delta) * k_top < 0.01
            delta = new
            if done:
                break
        k, peak, code = self.teeth(delta, k_top)
        hit = code >= lev
        n1 = np.cumsum(hit)
        if n1[-1] < 2:
            return None
        fb = self.refine(peak)
        # line-free null without the two strongest teeth (isolated lines are certain "teeth")
        strongest = np.zeros(k.size, dtype=bool)
        strongest[np.argsort(np.where(hit, self.w.r[peak], -np.inf))[::-1][:2]] = True
        drop = np.cumsum(strongest & hit)
        lp1 = np.minimum(0.0, table[k - drop, n1 - drop] + self.log10_trials1)
        # line-set null: peaks of this level in [Δ/2, (M+½)Δ]; hits within ±tol of k·Δ
        pk = self.peaks[self.peak_code >= lev]
        n_band = np.searchsorted(pk, (k + 0.5) * delta) - np.searchsorted(pk, 0.5 * delta)
        lp2 = np.zeros(k.size)
        for tol in TOLERANCES_BINS:
            n2 = np.cumsum(hit & (np.abs(fb - k * delta) <= tol))
            nb2 = np.maximum(n_band, n2)
            n2c = np.maximum(n2, 1)
            with np.errstate(divide="ignore"):
                p2 = special.betainc(n2c, nb2 - n2c + 1, min(1.0, 2.0 * tol / delta))
                lp = np.where(n2 > 0, np.log10(np.maximum(p2, 1e-300)), 0.0)
            cells = (k + 0.5) * delta / (2.0 * tol) * self.cells * self.n_lev
            cells *= len(TOLERANCES_BINS)
            lp = np.minimum(0.0, lp + np.log10(np.maximum(1.0, cells)))
            lp2 = np.minimum(lp2, lp)
        score = np.maximum(lp1, lp2)
        need = self.min_teeth if np.any(hit & (n1 >= self.min_teeth)) else 2
        valid = hit & (n1 >= need)
        j = int(np.argmin(np.where(valid, score, np.inf)))
        m = int(k[j])
        sel = hit & (k <= m)
        return Candidate(
            delta=delta, level=lev, m=m, k=k[sel], peak=peak[sel], fbin=fb[sel],
            log10_p1=float(lp1[j]), log10_p2=float(lp2[j]), n_lines=int(pk.size),
        )

    def sub_teeth(
        self, cand: Candidate, mult: int
    ) -> tuple[float, float, np.ndarray, np.ndarray]:
        """Power at ``j·Δ/m``, j not a multiple of m (module step 5).

        New teeth count when they are local maxima (not a tooth's skirt) and not on the mirror
        comb ``fs − h·Δ`` (when its position is predictable to better than Δ/(2m)). Returns the
        log10 significance of the *comparable* new teeth (within ``SUB_COMPARABLE_DB`` of the
        stronger neighbouring comb tooth): the sub-fundamental alone, or at least half as many
        as the comb has teeth reaching the comb's level (binomial tail over the new
        positions); the order-statistic significance of any new teeth (at least a quarter as
        many: weak sub-structure, flagged only); and the harmonic numbers (of Δ/m) and bins of
        the comparable, significant new teeth.
        """
        none = np.zeros(0, dtype=np.int64)
        d = cand.delta / mult
        top = (cand.m + 1) * mult - 1
        k, peak, _code = self.teeth(d, top)
        new = (k % mult) != 0
        k, peak, _code = k[new], peak[new], _code[new]
        if k.size == 0:
            return 0.0, 0.0, none, none
        r = self.w.r
        ok = (r[peak] >= r[peak - 1]) & (r[peak] >= r[peak + 1])
        ok &= ~self._mirror(cand, self.refine(peak), d / 2.0)
        lp = np.minimum(0.0, log10_gamma_sf(r[peak], self.w.a) + math.log10(3.0))
        lp = np.where(ok, lp, 0.0)
        # reference: the stronger of the nearest comb teeth below and above each new position
        main_db = 10.0 * np.log10(r[cand.peak])
        pos = k / mult
        below = np.clip(np.searchsorted(cand.k, pos) - 1, 0, cand.k.size - 1)
        above = np.clip(below + 1, 0, cand.k.size - 1)
        ref_db = np.maximum(main_db[below], main_db[above])
        strong = 10.0 * np.log10(r[peak]) >= ref_db - SUB_COMPARABLE_DB
        # (a) the sub-fundamental alone: comparable and significant
        first = float(lp[0]) if (k[0] == 1 and strong[0]) else 0.0
        # (b) at least half as many comparable new teeth at the comb's level as the comb has
        at_level = ok & strong & (_code >= cand.level)
        n_new = int(at_level.sum())
        tail = min(1.0, 3.0 * LEVEL_TAILS[cand.level - 1])
        many = 0.0
        if n_new >= max(2, math.ceil(cand.k.size / 2)):
            many = log10_binom_sf(n_new, k.size, tail) + math.log10(k.size)
        sig = min(first, many)
        sig_weak = _sub_significance(lp, k, max(2, math.ceil(cand.k.size / 4)))
        keep = strong & ok & (lp <= math.log10(SUB_ALPHA))
        return sig, sig_weak, k[keep], peak[keep]

    @staticmethod
    def _sd(cand: Candidate) -> float:
        """Standard error of the least-squares spacing (bins)."""
        kf = cand.k.astype(float)
        resid = cand.fbin - kf * cand.delta
        s2 = max(float(np.dot(resid, resid)) / max(1, kf.size - 1), 1.0 / 12.0)
        return math.sqrt(s2 / float(np.dot(kf, kf)))

    def on_comb(self, cand: Candidate, x: np.ndarray, tol_bins: float) -> np.ndarray:
        """Positions ``x`` (bins) within ``tol_bins`` (+ 3σ of the spacing × h) of ``h·Δ``."""
        h = np.rint(x / cand.delta)
        return np.abs(x - h * cand.delta) <= tol_bins + 3.0 * h * self._sd(cand)

    def _mirror(self, cand: Candidate, x: np.ndarray, limit: float) -> np.ndarray:
        """Positions ``x`` (bins) on the mirror comb ``fs − h·Δ`` (fs = nperseg bins)."""
        y = self.nperseg - x
        h = np.rint(y / cand.delta)
        tol = 1.5 + 3.0 * h * self._sd(cand)
        return (np.abs(y - h * cand.delta) <= tol) & (tol < limit)


def _sub_significance(lp: np.ndarray, k: np.ndarray, n_need: int) -> float:
    """log10 significance of new teeth (log10 tooth p-values ``lp`` at harmonics ``k``).

    (a) the sub-fundamental (k = 1) alone, or (b) at least ``n_need`` teeth by the order
    statistic P(≥ i of N uniform p-values ≤ p_(i)), × 64 for the i tried.
    """
    first = float(lp[0]) if k[0] == 1 else 0.0
    srt = np.sort(lp)
    i = np.arange(n_need, min(srt.size, 64) + 1)
    if i.size == 0:
        return first
    p_i = np.maximum(10.0 ** srt[i - 1], 1e-300)
    v = special.betainc(i, srt.size - i + 1, p_i)
    best_b = float(np.log10(np.maximum(v, 1e-300)).min())
    return min(first, best_b + math.log10(64.0))
