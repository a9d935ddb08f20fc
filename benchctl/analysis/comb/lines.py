"""Spectral lines above a robust noise floor, and the spacing of an equally spaced comb.

Lines: the floor is a running median of the PSD in dB (``median_window_bins`` bins); a line is a
local maximum whose level exceeds the floor by ≥ ``prominence_db`` dB; its frequency is refined
by a parabola through the three dB values around the maximum. Bins below ``min_freq_hz`` (default
two bins) are ignored.

Comb spacing: all pairwise differences ``f_j - f_i`` of the lines are histogrammed (bins of two
PSD resolutions); its local maxima holding ≥ 25 % of the largest count are the candidate
spacings (the 24 strongest; a comb ``f0 + k Δ`` gives counts at Δ, 2Δ, …; never at Δ/2).
Each candidate Δ is scored by how many lines fall into at most ``max_families`` (4) phase
clusters of
``frac(f_i / Δ)`` (width ±w, w = max(0.02, 3 resolutions/Δ)). A cluster counts only when it
holds ≥ max(3, λ + 4√λ + 2) lines, λ = 2w·n being what n random phases put in one window (on
a perfect, exact line list it needs 4 lines at ≥ 150 resolutions spacing, 5 at 100, 6 at 60, 8 at
40, 15 at 20 and 70 at 10 — blind at small spacing, and not harmonic-safe: use
:func:`benchctl.analysis.comb.detect_comb` for beat combs ``k·Δ`` from 0 Hz); the score is the
lines in the counted clusters minus λ each: one
*family* for the
comb, others for its images (e.g. the mirror ``f_frame - k Δ``, intermodulation) whose offsets
differ. Spurious lines and missing members only lower the score; 2Δ splits each family into two
clusters and scores about half. The best-scoring candidate
(a larger score must win by > 5 %, so the shorter spacing wins ties) is refined by one
least-squares fit ``f_i = offset_cluster + k_i Δ`` with a common Δ. ``spacing_stderr_hz`` is its
standard error (residual variance at least resolution²/12); ``offset_hz`` is the first
cluster's offset modulo Δ; ``coherence`` = ``|mean exp(2πi f/Δ)|`` over the members.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import median_filter
from scipy.signal import find_peaks

from benchctl.analysis._base import Result
from benchctl.analysis.spectrum.welch import Psd


@dataclass(frozen=True)
class Lines(Result):
    """Detected lines: ``freq_hz`` (Hz, refined), ``psd_g2_hz`` at the peak bin, ``floor_g2_hz``
    (running median), ``prominence_db`` above the floor."""

    freq_hz: np.ndarray
    psd_g2_hz: np.ndarray
    floor_g2_hz: np.ndarray
    prominence_db: np.ndarray
    threshold_db: float


def find_lines(
    psd: Psd,
    prominence_db: float = 10.0,
    median_window_bins: int = 101,
    min_freq_hz: float | None = None,
    max_lines: int = 500,
) -> Lines:
    """Lines above the running-median floor (see module docstring)."""
    p = np.maximum(psd.psd_g2_hz, np.finfo(float).tiny)
    db = 10.0 * np.log10(p)
    win = max(3, int(median_window_bins) | 1)
    floor_db = median_filter(db, size=win, mode="nearest")
    excess = db - floor_db
    f_min = 2.0 * psd.resolution_hz if min_freq_hz is None else min_freq_hz
    idx, _ = find_peaks(excess, height=prominence_db)
    idx = idx[(psd.freq_hz[idx] >= f_min) & (idx > 0) & (idx < db.size - 1)]
    if idx.size > max_lines:
        idx = np.sort(idx[np.argsort(excess[idx])[::-1][:max_lines]])
    y0, y1, y2 = db[idx - 1], db[idx], db[idx + 1]
    den = y0 - 2.0 * y1 + y2
    with np.errstate(divide="ignore", invalid="ignore"):
        shift = np.where(den < 0, 0.5 * (y0 - y2) / den, 0.0)
    shift = np.clip(shift, -0.5, 0.5)
    return Lines(
        freq_hz=psd.freq_hz[idx] + shift * psd.resolution_hz,
        psd_g2_hz=psd.psd_g2_hz[idx],
        floor_g2_hz=10.0 ** (floor_db[idx] / 10.0),
        prominence_db=excess[idx],
        threshold_db=float(prominence_db),
    )


def _empty_int() -> np.ndarray:
    return np.zeros(0, dtype=np.int64)


def _empty_float() -> np.ndarray:
    return np.zeros(0)


@dataclass(frozen=True)
class Comb(Result):
    """An equally spaced line comb ``f = offset_hz + k · spacing_hz`` (Hz).

    Two producers. :func:`comb_spacing` (``method="pairwise-lines"``): any offset, ``members`` =
    indices into the line list, the fields after ``members`` keep their defaults.
    :func:`benchctl.analysis.comb.detect_comb` (``method="harmonic"``): beat comb ``k · Δ`` from
    0 Hz (``offset_hz`` = 0), ``members`` = PSD bin indices of the teeth, ``n_members`` = teeth
    found, ``n_lines`` = significant peaks (at the teeth's level) in the band, and:

    * ``p_value``/``log10_p_value``: probability of a comb at least this good under the line-free
      and the unrelated-lines nulls, look-elsewhere over all spacings included (the larger);
    * ``candidate_spacing_hz``: the best spacing even when not ``found`` (then ``spacing_hz`` is
      ``None``); ``n_harmonics``: harmonics 1…M examined for the teeth;
    * ``teeth_k`` (harmonic numbers), ``teeth_freq_hz`` (refined, Hz), ``teeth_prominence_db``
      (dB above the mean floor), ``teeth_psd_g2_hz`` and ``floor_g2_hz`` (g²/Hz);
    * ``threshold_db``: tooth level used (dB above the floor); ``resolution_hz``,
      ``bins_per_spacing``, ``dof`` (χ² degrees of freedom of a bin), ``psd_nperseg``,
      ``psd_n_segments``, ``search_range_hz``; ``sub_tested_hz``: the smallest sub-spacing
      Δ/m (m ≤ 5) whose positions were examined for power (Hz; None: not even Δ/2);
      ``flags``: warnings ("too few teeth", "not significant", "fundamental ambiguous",
      "fundamental unresolved" (a sub-spacing Δ/m, m ≤ 5, is below what the record resolves:
      the comb may be a harmonic of one finer than that), "fundamental from a finer PSD" (the
      comb Δ/m found on a PSD up to 4× finer replaced it), "fundamental checked on a finer
      PSD" (Δ itself confirmed there),
      "spacing at the resolution limit", "spacing at the search edge", "few averaged
      segments", "teeth capped", "empty search range").
    """

    found: bool
    spacing_hz: float | None
    spacing_stderr_hz: float | None
    offset_hz: float | None
    coherence: float | None
    n_members: int
    n_lines: int
    members: np.ndarray
    method: str = "pairwise-lines"
    p_value: float | None = None
    log10_p_value: float | None = None
    candidate_spacing_hz: float | None = None
    n_harmonics: int = 0
    teeth_k: np.ndarray = field(default_factory=_empty_int)
    teeth_freq_hz: np.ndarray = field(default_factory=_empty_float)
    teeth_prominence_db: np.ndarray = field(default_factory=_empty_float)
    teeth_psd_g2_hz: np.ndarray = field(default_factory=_empty_float)
    floor_g2_hz: np.ndarray = field(default_factory=_empty_float)
    threshold_db: float | None = None
    resolution_hz: float | None = None
    bins_per_spacing: float | None = None
    dof: float | None = None
    psd_nperseg: int | None = None
    psd_n_segments: int | None = None
    search_range_hz: tuple[float, float] | None = None
    flags: tuple[str, ...] = ()
    sub_tested_hz: float | None = None


def _coherence(f: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """|mean exp(2πi ν f)| for each trial ν = 1/Δ."""
    ph = 2.0 * np.pi * nu[:, None] * f[None, :]
    return np.hypot(np.cos(ph).sum(axis=1), np.sin(ph).sum(axis=1)) / max(1, f.size)


def _clusters(phase: np.ndarray, tol: float, k: int) -> list[np.ndarray]:
    """Up to ``k`` groups of circular phases (in [0, 1)) within ±tol of a common centre."""
    groups: list[np.ndarray] = []
    left = np.arange(phase.size)
    for _ in range(k):
        if left.size == 0:
            break
        d = np.abs(phase[left][:, None] - phase[left][None, :])
        d = np.minimum(d, 1.0 - d)
        near = d <= tol
        best = int(np.argmax(near.sum(axis=1)))
        members = left[near[best]]
        groups.append(members)
        left = np.setdiff1d(left, members)
    return groups


def comb_spacing(
    freq_hz: np.ndarray,
    resolution_hz: float,
    min_spacing_hz: float | None = None,
    max_spacing_hz: float | None = None,
    min_members: int = 3,
    candidate_fraction: float = 0.25,
    max_families: int = 4,
    max_candidates: int = 24,
) -> Comb:
    """Fundamental spacing of the equally spaced subset(s) of ``freq_hz`` (module docstring)."""
    f = np.sort(np.asarray(freq_hz, dtype=float))
    n = f.size
    empty = Comb(False, None, None, None, None, 0, n, np.zeros(0, dtype=np.int64))
    if n < min_members:
        return empty
    d_min = max(min_spacing_hz or 0.0, 3.0 * resolution_hz)
    d_max = max_spacing_hz or (f[-1] - f[0]) / (min_members - 1)
    if d_max <= d_min:
        return empty
    # 1. candidate spacings: local maxima of the pairwise-difference histogram
    diffs = (f[None, :] - f[:, None])[np.triu_indices(n, 1)]
    diffs = diffs[(diffs >= d_min) & (diffs <= d_max)]
    if diffs.size == 0:
        return empty
    width = 2.0 * resolution_hz
    edges = np.arange(d_min - width, d_max + 2 * width, width)
    counts, _ = np.histogram(diffs, edges)
    smooth = np.convolve(counts, np.ones(3), mode="same")
    loc = np.flatnonzero(
        (smooth[1:-1] >= smooth[:-2]) & (smooth[1:-1] >= smooth[2:]) & (smooth[1:-1] > 0)
    ) + 1
    loc = loc[smooth[loc] >= candidate_fraction * float(smooth.max())]
    loc = np.sort(loc[np.argsort(smooth[loc])[::-1][:max_candidates]])
    # 2. score: lines explained by at most max_families phase clusters (comb + images)
    best: tuple[int, float, list[np.ndarray]] | None = None
    for j in loc:
        c0 = edges[j] + width / 2.0
        near = diffs[np.abs(diffs - c0) <= 1.5 * width]
        cand = float(np.median(near)) if near.size else c0
        tol = max(0.02, 3.0 * resolution_hz / cand)
        lam = n * min(1.0, 2.0 * tol)  # lines a random phase pattern puts in one cluster
        need = max(min_members, lam + 4.0 * math.sqrt(lam) + 2.0)
        groups = [
            g for g in _clusters(np.mod(f / cand, 1.0), tol, max_families) if g.size >= need
        ]
        support = sum(g.size for g in groups)
        excess = support - lam * len(groups)
        if support >= min_members and excess > 0 and (best is None or excess > best[0] * 1.05):
            best = (excess, cand, groups)
    if best is None:
        return empty
    _, spacing, groups = best
    # 3. least squares: common spacing, one offset per cluster
    members = np.concatenate(groups)
    labels = np.concatenate([np.full(g.size, i) for i, g in enumerate(groups)])
    stderr = math.inf
    offset = 0.0
    for _ in range(2):
        k = np.round((f[members] - f[members[0]]) / spacing)
        cols = [(labels == i).astype(float) for i in range(len(groups))]
        A = np.column_stack([*cols, k])
        coef, *_ = np.linalg.lstsq(A, f[members], rcond=None)
        spacing = float(coef[-1])
        resid = f[members] - A @ coef
        cov_scale = float(np.linalg.pinv(A.T @ A)[-1, -1])
        dof = max(1, members.size - A.shape[1])
        s2 = max(float((resid**2).sum()) / dof, resolution_hz**2 / 12.0)
        stderr = math.sqrt(s2 * cov_scale)
        offset = float(np.mod(coef[0], spacing))
    order = np.argsort(members)
    coh = float(_coherence(f[members], np.array([1.0 / spacing]))[0])
    return Comb(
        found=True,
        spacing_hz=spacing,
        spacing_stderr_hz=stderr,
        offset_hz=offset,
        coherence=coh,
        n_members=int(members.size),
        n_lines=n,
        members=members[order],
    )
