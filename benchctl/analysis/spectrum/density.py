"""Noise density: the mean of the Welch PSD over a band, its interval and its caveats.

Estimator. D² = the mean of the one-sided Welch PSD (g²/Hz) over the bins of the band, the
bins of significant spectral lines left out; the noise density is √D² in µg/√Hz. For white
(or, over the band, smooth) noise the Welch PSD of every bin has the expectation S whatever
the segment count, so D² is unbiased at any ``nperseg`` — also for one segment, where the
old median of the bins was 16.7 % low (the median of χ²₂/2 is ln 2) — and, by Parseval, does
not depend on the resolution. √D² is biased by −1/(4ν) relative (ν below), far below its
standard error 1/√(2ν).

Interval. D² ≈ S·χ²_ν/ν with the equivalent degrees of freedom ν of the band mean
(:func:`benchctl.analysis.spectrum.edf.band_mean_dof`: segments, their overlap, the
correlation of neighbouring bins, the spectrum's shape over the band from its running-median
floor). The two-sided interval at ``confidence`` (68.3 %) is
[√(D²·ν/χ²_ν(1 − p)), √(D²·ν/χ²_ν(p))], p = (1 − confidence)/2.

Lines. A mean is raised by lines, so bins whose PSD exceeds the running-median floor (of
``floor_window_bins`` bins, scaled to the mean by the χ² median) by more than the level that
white noise passes in one bin of the band with probability ``line_alpha`` (Bonferroni over the
band's bins, the floor's own scatter included) are *line bins*; each line's region (the bins
around it above the floor, at least ±2 bins: the Hann main lobe) is left out and named in the
notes with the share of the band's power it held. White noise loses a line region in
≈ ``line_alpha`` of records, which leaves the mean unbiased to far below its interval.
Weaker lines stay in and raise D² by their power over the band width.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage, optimize, special
from scipy.stats import chi2, gamma

from benchctl.analysis._base import Result
from benchctl.analysis.spectrum.edf import band_mean_dof, bin_correlation_factor, welch_bin_dof
from benchctl.analysis.spectrum.tail import bin_survival
from benchctl.analysis.spectrum.welch import Psd

#: smallest half-width of a line region, bins (the Hann main lobe)
LINE_HALF_WIDTH_BINS = 2
#: a line stands at least this far above the floor, dB (as ``find_lines``' default): weaker
#: narrow features change the band mean by less than their share of the band
LINE_MIN_DB = 10.0
#: bins on each side of a peak whose median are its shoulders (beyond the Hann main lobe)
SHOULDER_BINS = (4, 8)
#: a strong line's shoulders (sidelobes) are at least this far below its peak, dB
SHOULDER_DB = 35.0
#: lines named in a note (the strongest)
NOTE_LINES = 5


@dataclass(frozen=True)
class NoiseDensity(Result):
    """Noise density ``value_ug_rthz`` (µg/√Hz, one-sided) over ``band_hz`` (Hz) with its
    two-sided ``confidence`` interval ``ci_ug_rthz`` (low, high), its equivalent degrees of
    freedom ``dof``; ``n_bins`` bins averaged of ``n_band_bins`` in the band;
    ``lines_hz``: the line regions left out (peak frequency, Hz, strongest first) holding
    ``line_power_fraction`` of the band's power; ``notes``: one sentence each."""

    value_ug_rthz: float
    ci_ug_rthz: tuple[float, float]
    dof: float
    confidence: float
    band_hz: tuple[float, float]
    n_bins: int
    n_band_bins: int
    lines_hz: tuple[float, ...]
    line_power_fraction: float
    notes: tuple[str, ...]


def _floor(p: np.ndarray, a: float, win: int, n_eff: float) -> tuple[np.ndarray, float]:
    """Running-median floor (``win`` bins) of the band's bins ``p`` scaled to the mean
    (g²/Hz), and the relative variance of that floor (the median of ``n_eff`` independent
    Gamma(a) bins)."""
    med = ndimage.median_filter(p, size=win, mode="mirror")
    m = float(special.gammaincinv(a, 0.5) / a)
    f_m = float(gamma.pdf(m, a, scale=1.0 / a))
    rel_var = 1.0 / (4.0 * max(1.0, n_eff) * (f_m * m) ** 2)
    return med / m, rel_var


def _line_threshold(shape: tuple[str, int, int, int], rel_var: float, tail: float) -> float:
    """x with P(PSD/floor > x) = ``tail`` for a Welch bin (:mod:`.tail`) over a floor with a
    log-normal relative error of variance ``rel_var`` (Gauss–Hermite over the floor error)."""
    nodes, w = np.polynomial.hermite_e.hermegauss(24)
    w = w / w.sum()
    shift = np.exp(nodes * math.sqrt(math.log1p(rel_var)))

    def excess(x: float) -> float:
        return float(np.dot(w, bin_survival(x * shift, *shape))) - tail

    lo, hi = 1.0, 1.5
    while excess(hi) > 0:
        lo, hi = hi, 1.0 + 2.0 * (hi - 1.0)
    return float(optimize.brentq(excess, lo, hi, xtol=1e-4))


def _shoulder_max(shape: tuple[str, int, int, int], a: float) -> float:
    """Largest median of the 10 shoulder bins that is still the floor: the median of X
    (Gamma approximation, in mean units) + 3 standard errors of a median of 10 bins (their
    correlation included)."""
    med = float(special.gammaincinv(a, 0.5) / a)
    f_m = float(gamma.pdf(med, a, scale=1.0 / a))
    n_eff = 2 * (SHOULDER_BINS[1] - SHOULDER_BINS[0] + 1) / bin_correlation_factor(*shape)
    return med + 3.0 / (2.0 * f_m * math.sqrt(max(1.0, n_eff)))


def _line_regions(r: np.ndarray, thr: float, shoulder_max: float) -> np.ndarray:
    """Labels (1…) of the line regions of the whitened band ``r`` (0: not a line).

    A line is narrower than a bin: a significant peak (``r > thr``) whose shoulders — the
    median of ``r`` at 4…8 bins on both sides, beyond the Hann main lobe — lie at the floor
    (≤ ``shoulder_max``) or ≥ :data:`SHOULDER_DB` dB below the peak (a strong line's
    sidelobes). Broad features (a resonance a few bins wide) are noise and stay in. The
    region is the peak ± :data:`LINE_HALF_WIDTH_BINS` bins and the bins next to it above the
    floor."""
    hit = np.flatnonzero(r > thr)
    out = np.zeros(r.size, dtype=np.int64)
    if hit.size == 0:
        return out
    above = r > 1.0
    for i in hit[np.argsort(r[hit])[::-1]]:
        if out[i]:
            continue
        sh = np.concatenate((r[max(0, i - SHOULDER_BINS[1]) : max(0, i - SHOULDER_BINS[0] + 1)],
                             r[i + SHOULDER_BINS[0] : i + SHOULDER_BINS[1] + 1]))
        level = float(np.median(sh)) if sh.size else 1.0
        if level > max(shoulder_max, 1.0 + (r[i] - 1.0) * 10.0 ** (-SHOULDER_DB / 10.0)):
            continue
        a, b = max(0, i - LINE_HALF_WIDTH_BINS), min(r.size - 1, i + LINE_HALF_WIDTH_BINS)
        while a > 0 and above[a - 1]:
            a -= 1
        while b < r.size - 1 and above[b + 1]:
            b += 1
        out[a : b + 1] = int(out.max()) + 1
    return out


def _peak_hz(psd: Psd, i: int) -> float:
    """Frequency (Hz) of the peak at bin ``i``: parabola through the log PSD of its three bins."""
    p = np.asarray(psd.psd_g2_hz, dtype=float)
    if not 0 < i < p.size - 1 or min(p[i - 1], p[i], p[i + 1]) <= 0:
        return float(psd.freq_hz[i])
    y0, y1, y2 = np.log(p[i - 1 : i + 2])
    den = y0 - 2.0 * y1 + y2
    shift = 0.5 * (y0 - y2) / den if den < 0 else 0.0
    return float(psd.freq_hz[i] + np.clip(shift, -0.5, 0.5) * psd.resolution_hz)


def noise_density(
    psd: Psd,
    band_hz: tuple[float, float],
    *,
    confidence: float = 0.683,
    line_alpha: float = 0.01,
    floor_window_bins: int = 101,
) -> NoiseDensity:
    """The noise density of ``psd`` over ``band_hz = (low, high)`` Hz (inclusive); see the
    module docstring. Raises ValueError when the band holds no bin."""
    lo, hi = band_hz
    sel = np.flatnonzero((psd.freq_hz >= lo) & (psd.freq_hz <= hi))
    if sel.size == 0:
        raise ValueError(f"no PSD bins in band {lo:g}…{hi:g} Hz")
    p = np.asarray(psd.psd_g2_hz, dtype=float)[sel]
    shape = (psd.window, psd.nperseg, psd.noverlap, psd.n_segments)
    a = welch_bin_dof(*shape) / 2.0
    win = max(3, min(int(floor_window_bins), sel.size) | 1)
    floor, rel_var = _floor(p, a, win, win / bin_correlation_factor(*shape))
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(floor > 0, p / floor, 0.0)
    labels = np.zeros(sel.size, dtype=np.int64)
    if sel.size >= 8:
        thr = _line_threshold(shape, rel_var, line_alpha / sel.size)
        thr = max(thr, 10.0 ** (LINE_MIN_DB / 10.0))
        labels = _line_regions(r, thr, _shoulder_max(shape, a))
    keep = labels == 0
    if not keep.any():  # the whole band is one line: nothing else to average
        keep = np.ones(sel.size, dtype=bool)
        labels = np.zeros(sel.size, dtype=np.int64)
    d2 = float(p[keep].mean())
    smooth = ndimage.uniform_filter1d(floor, size=win, mode="nearest")  # the weights' noise
    if not np.all(smooth[keep] > 0):  # a constant record (PSD 0) or underflow: flat weights
        smooth = np.ones(sel.size)
    weights = np.where(keep, smooth, 0.0)  # would lower ν
    nu = band_mean_dof(*shape, weights)  # the band's bins are contiguous
    q = (1.0 - confidence) / 2.0
    ci = (math.sqrt(d2 * nu / chi2.ppf(1.0 - q, nu)) * 1e6,
          math.sqrt(d2 * nu / chi2.ppf(q, nu)) * 1e6)
    peaks: list[tuple[float, float]] = []  # (excess power, frequency)
    for j in range(1, int(labels.max()) + 1):
        idx = np.flatnonzero(labels == j)
        top = int(idx[np.argmax(p[idx])])
        peaks.append((float(np.sum(p[idx] - d2)), _peak_hz(psd, sel[0] + top)))
    peaks.sort(reverse=True)
    frac = float(p[~keep].sum() / p.sum()) if peaks else 0.0
    notes: list[str] = []
    if peaks:
        named = ", ".join(f"{f:.5g}" for _, f in peaks[:NOTE_LINES])
        more = f" and {len(peaks) - NOTE_LINES} more" if len(peaks) > NOTE_LINES else ""
        notes.append(
            f"{len(peaks)} spectral line{'s' if len(peaks) > 1 else ''} in the density band "
            f"(at {named}{more} Hz) left out of the noise density: "
            f"{100 * frac:.3g} % of the band's power, {int((~keep).sum())} of {sel.size} bins")
    return NoiseDensity(
        value_ug_rthz=math.sqrt(d2) * 1e6, ci_ug_rthz=ci, dof=float(nu),
        confidence=float(confidence), band_hz=(float(lo), float(hi)), n_bins=int(keep.sum()),
        n_band_bins=int(sel.size), lines_hz=tuple(f for _, f in peaks),
        line_power_fraction=frac, notes=tuple(notes),
    )


def noise_density_ug_rthz(psd: Psd, band_hz: tuple[float, float]) -> float:
    """The noise density (µg/√Hz) of :func:`noise_density`, its value only."""
    return noise_density(psd, band_hz).value_ug_rthz
