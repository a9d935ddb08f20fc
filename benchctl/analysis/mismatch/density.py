"""Noise density of the frame record: the sensor's white floor after the hold or the decimation.

The sensor's update sequence is white up to its bandwidth ODR/2 (one-sided density √2·N in
g/√Hz, variance σ² = N²·f_u per update). The frame record's autocovariance is
R_f(h) = γ_u(∞) − γ_f(h) (:mod:`.variogram`; zero for h·f_u/f_r ≥ 2), so its one-sided PSD at
the frame rate is the finite sum

    S_f(f) = (2/f_r)·[R_f(0) + 2·Σ_{h ≥ 1} R_f(h)·cos(2π f h / f_r)]        [g²/Hz]

* skip (f_u > f_r): R_f(h ≥ 1) = 0, S_f = 2N²·f_u/f_r — flat, the band f_r/2 … f_u/2 aliased
  down: the density is √2·N·√(f_u/f_r);
* hold (f_u < f_r): R_f(h) = σ²·(1 − h·f_u/f_r)₊, S_f = 2N²·Σ_k sinc²((f + k f_r)/f_u) — the
  hold's sinc² roll-off towards f_u (0.875 in power at f_u/5), with its images folded.

The sensor's own PSD is the same sum with f_r = f_u (frames = updates): 2N² for white noise,
4Q²f_u·(1 − cos(2πf/f_u)) for Q. The density ratio compares both over the same band.

Only the stationary terms (N, and Q = white noise of the *phase*) have a floor; flicker, random
walk and ramp are taken as negligible inside a density band (state it when they are not).
The density estimator is the median ASD over the band's Welch bins
(:func:`benchctl.analysis.spectrum.welch.noise_density_ug_rthz`), so the expected as-sampled
density is the median of √S_f over the same bins.
"""

from __future__ import annotations

import math

import numpy as np

from benchctl.analysis.mismatch.variogram import SensorNoise, frame_variogram, update_variogram

_STATIONARY = ("N", "Q")


def frame_psd(noise: SensorNoise, freq_hz: np.ndarray, f_r: float, f_u: float,
              dup_fraction: float = 0.0) -> np.ndarray:
    """Expected one-sided PSD (g²/Hz) of the frame record at ``freq_hz`` (Hz, 0 … f_r/2) from
    the stationary terms N and Q of ``noise``."""
    f = np.asarray(freq_hz, dtype=float)
    h_max = math.ceil((2.0 + len(noise.rho)) * f_r / f_u) + 2
    lags = np.arange(h_max + 1, dtype=float)
    cov = np.zeros(lags.size)
    for name in _STATIONARY:
        value = noise.get(name)
        if value == 0.0:
            continue
        var = float(update_variogram(name, value, np.array([1e9]), f_u, noise.rho)[0])
        cov += var - frame_variogram(name, value, lags, f_r, f_u, dup_fraction, noise.rho)
    phase = 2.0 * math.pi * np.outer(f, lags[1:]) / f_r
    return (2.0 / f_r) * (cov[0] + 2.0 * np.cos(phase) @ cov[1:])


def band_bins(band_hz: tuple[float, float], f_r: float, nperseg: int) -> np.ndarray:
    """Frequencies (Hz) of the Welch bins k·f_r/nperseg inside ``band_hz`` (inclusive)."""
    lo, hi = band_hz
    step = f_r / nperseg
    k = np.arange(math.ceil(lo / step - 1e-9), math.floor(hi / step + 1e-9) + 1)
    k = k[(k >= 0) & (k <= nperseg // 2)]
    if k.size == 0:
        raise ValueError(f"no PSD bins in band {lo:g}…{hi:g} Hz")
    return k * step


def density_ratio(noise: SensorNoise, band_hz: tuple[float, float], f_r: float, f_u: float, *,
                  nperseg: int, dup_fraction: float = 0.0) -> float:
    """Expected band density of the frame record (median ASD over the band's Welch bins) over
    the sensor's own band density (its update record's PSD, = 2N² without Q, at the same
    frequencies: the band lies below min(f_r, f_u)/2). ``noise`` needs N > 0 or Q > 0."""
    if noise.N <= 0 and noise.Q <= 0:
        raise ValueError("the density ratio needs a white term N > 0 or Q > 0")
    f = band_bins(band_hz, f_r, nperseg)
    frame = np.maximum(frame_psd(noise, f, f_r, f_u, dup_fraction), 0.0)
    own = np.maximum(frame_psd(noise, f, f_u, f_u), 0.0)
    return float(np.median(np.sqrt(frame)) / np.median(np.sqrt(own)))


def white_long_tau_ratio(f_r: float, f_u: float) -> float:
    """Closed form of N′/N at long τ (white noise alone): skip √(f_u/f_r); hold
    √(1 + φ(1 − φ)/r²), r = f_r/f_u, φ = frac(r) — the updates are held ⌊r⌋ or ⌈r⌉ frames, and
    unequal weights raise the variance of the frame mean (largest, +5.4 %, at r = 1.5)."""
    if f_u >= f_r:
        return math.sqrt(f_u / f_r)
    r = f_r / f_u
    phi = r - math.floor(r)
    return math.sqrt(1.0 + phi * (1.0 - phi) / r**2)
