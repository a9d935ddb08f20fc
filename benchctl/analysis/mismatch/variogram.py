"""The record the MCU sees: the sensor's update sequence re-sampled at the read rate, as variograms.

The sensor produces one value per update at ``f_u`` (Hz), band-limited by its own filter to
ODR/2, so its update sequence is the reference ("referred to the sensor"). The MCU reads at
``f_r`` (Hz): frame ``k`` returns the update held in the data registers at its read instant,
``n(k) = floor(φ + k·ρ)``, ``ρ = f_u / f_r`` — a zero-order hold of the update sequence sampled
at the frame instants. ``ρ < 1`` (*hold*): frames repeat an update ≈ 1/ρ times; ``ρ > 1``
(*skip*): frames decimate the updates (⌊ρ⌋ or ⌈ρ⌉ apart), aliasing the band f_r/2 … f_u/2 down.

With the read phase uniform over the record (φ + kρ equidistributes), the lag between the updates
seen by two frames ``h`` apart is ⌊hρ⌋ with probability 1 − frac(hρ) and ⌊hρ⌋ + 1 otherwise, so the
frame variogram γ_f(h) = ½E[(y_{k+h} − y_k)²] is the *linear interpolation* of the update
variogram γ_u at hρ. This holds for every noise with stationary increments, so one formula covers
white noise, quantization, flicker, random walk and a ramp (IEEE 952 terms, in g, s):

===========  =============================================  ==============================
term         update variogram γ_u(j), j ≥ 1 (γ_u(0) = 0)    sensor AVAR
===========  =============================================  ==============================
Q  (g·s)     3Q²f_u² (j = 1), 2Q²f_u² (j ≥ 2)               3Q²/τ²
N  (g/√Hz)   N²·f_u                                         N²/τ
B  (g)       (B²/π)·Cin(πj) (one-sided PSD B²/(π f))        (2 ln 2/π)·B²
K  (g/√s)    K²·j/(2 f_u)                                   K²τ/3
R  (g/s)     R²·j²/(2 f_u²)                                 R²τ²/2
===========  =============================================  ==============================

(Cin(x) = γ_E + ln x − Ci(x).) *Torn reads repaired* by the previous sample duplicate a fraction
``p`` of the frames when the previous frame saw another update (ρ > 1): γ'(h) = (1 − 2p)γ(h) +
p·γ(h − 1) + p·γ(h + 1).

Overlapping AVAR of ``m`` frames (τ = m/f_r) from any variogram (weights of the second difference
of the phase): AVAR(m) = (1/m²)·[Σ_{h=1}^{2m−1} (m − |h − m|)·γ(h) − 2·Σ_{h=1}^{m−1} (m − h)·γ(h)],
evaluated with prefix sums up to lag ``LAG_CAP``; beyond it each term's ratio to its sensor AVAR
is held at its value at the cap (every ratio is constant to < 10⁻⁵ there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import sici

from benchctl.analysis._base import Result

TERMS: tuple[str, ...] = ("Q", "N", "B", "K", "R")
LAG_CAP = 1 << 20
_EULER = 0.5772156649015329
_FLICKER = 2.0 * math.log(2.0) / math.pi


@dataclass(frozen=True)
class SensorNoise(Result):
    """IEEE 952 coefficients of the sensor's update sequence: ``Q`` g·s, ``N`` g/√Hz (one-sided
    white density √2·N at long τ), ``B`` g, ``K`` g/√s, ``R`` g/s; 0 = term absent. ``rho``:
    autocorrelation of the white term's updates at lags 1, 2, … (the sensor's own filter
    narrower than ODR/2); () = white up to ODR/2, i.i.d. updates."""

    Q: float = 0.0
    N: float = 0.0
    B: float = 0.0
    K: float = 0.0
    R: float = 0.0
    rho: tuple[float, ...] = ()

    def get(self, name: str) -> float:
        return float(getattr(self, name))

    def only(self, name: str) -> SensorNoise:
        """This noise with every term but ``name`` set to 0 (``rho`` kept)."""
        return SensorNoise(**{name: self.get(name)}, rho=self.rho)

    def unit(self, name: str) -> SensorNoise:
        """Term ``name`` alone with coefficient 1 (``rho`` kept)."""
        return SensorNoise(**{name: 1.0}, rho=self.rho)


def sensor_avar(noise: SensorNoise, tau_s: np.ndarray) -> np.ndarray:
    """IEEE 952 AVAR (g²) of the sensor's own record at ``tau_s`` (s)."""
    t = np.asarray(tau_s, dtype=float)
    return (3.0 * noise.Q**2 / t**2 + noise.N**2 / t + _FLICKER * noise.B**2
            + noise.K**2 * t / 3.0 + noise.R**2 * t**2 / 2.0)


def update_variogram(name: str, value: float, lags: np.ndarray, f_u: float,
                     rho: tuple[float, ...] = ()) -> np.ndarray:
    """γ_u (g²) of term ``name`` with coefficient ``value`` at integer update lags ``lags``;
    ``rho`` (N only): the updates' autocorrelation at lags 1 … L, σ² = N²f_u/(1 + 2Σρ) so that
    the long-τ AVAR stays N²/τ, γ_u(j) = σ²(1 − ρ_j)."""
    j = np.asarray(lags, dtype=float)
    pos = j > 0
    out = np.zeros_like(j)
    if value == 0.0:
        return out
    v2 = value * value
    if name == "N":
        r = np.asarray(rho, dtype=float)
        sigma2 = v2 * f_u / (1.0 + 2.0 * float(r.sum()))
        out[pos] = sigma2
        if r.size:
            near = pos & (j <= r.size)
            out[near] = sigma2 * (1.0 - r[j[near].astype(np.int64) - 1])
    elif name == "Q":
        out[pos] = np.where(j[pos] == 1, 3.0, 2.0) * v2 * f_u * f_u
    elif name == "B":
        x = math.pi * j[pos]
        out[pos] = v2 / math.pi * (_EULER + np.log(x) - sici(x)[1])
    elif name == "K":
        out = v2 * j / (2.0 * f_u)
    elif name == "R":
        out = v2 * j * j / (2.0 * f_u * f_u)
    else:
        raise ValueError(f"unknown noise term {name!r} (allowed: {', '.join(TERMS)})")
    return out


def frame_variogram(name: str, value: float, lags: np.ndarray, f_r: float, f_u: float,
                    dup_fraction: float = 0.0, rho: tuple[float, ...] = ()) -> np.ndarray:
    """γ_f (g²) of term ``name`` in the frame record at integer frame lags ``lags`` (≥ 0): the
    update variogram interpolated at lag·f_u/f_r; ``dup_fraction`` of frames duplicated."""
    ratio = f_u / f_r

    def interp(h: np.ndarray) -> np.ndarray:
        x = np.abs(h) * ratio
        lo = np.floor(x)
        w = x - lo
        return (1.0 - w) * update_variogram(name, value, lo, f_u, rho) + w * update_variogram(
            name, value, lo + 1.0, f_u, rho)

    h = np.asarray(lags, dtype=float)
    g = interp(h)
    if dup_fraction > 0.0:
        p = dup_fraction
        g = np.where(h > 0, (1.0 - 2.0 * p) * g + p * interp(h - 1.0) + p * interp(h + 1.0), 0.0)
    return g


def avar_from_variogram(gamma: np.ndarray, ms: np.ndarray) -> np.ndarray:
    """Overlapping AVAR (g²) in units of samples for averaging factors ``ms`` from a variogram
    ``gamma[h]`` given at lags h = 0 … ≥ 2·max(ms) − 1 (module formula, prefix sums)."""
    g = np.asarray(gamma, dtype=np.longdouble)
    h = np.arange(g.size, dtype=np.longdouble)
    s0 = np.cumsum(g)
    s1 = np.cumsum(h * g)
    m = np.asarray(ms, dtype=np.int64)
    if m.size and 2 * int(m.max()) - 1 >= g.size:
        raise ValueError("variogram too short for the largest averaging factor")
    mf = m.astype(np.longdouble)
    top = 2 * m - 1
    cross = s1[m] + 2 * mf * (s0[top] - s0[m]) - (s1[top] - s1[m])
    within = 2 * (mf * s0[m - 1] - s1[m - 1])
    return np.asarray((cross - within) / mf**2, dtype=float)


def _term_avar(name: str, value: float, lags: np.ndarray, ms: np.ndarray, f_r: float,
               f_u: float, dup_fraction: float, rho: tuple[float, ...]) -> np.ndarray:
    """AVAR of one term from its frame variogram; for the stationary terms (N, Q) the constant
    γ(∞) is taken out first (its AVAR is γ(∞)/m exactly), which keeps the prefix sums exact."""
    gamma = frame_variogram(name, value, lags, f_r, f_u, dup_fraction, rho)
    if name not in ("N", "Q"):
        return avar_from_variogram(gamma, ms)
    const = float(update_variogram(name, value, np.array([1e9]), f_u, rho)[0])
    rest = np.where(lags > 0, gamma - const, 0.0)
    return const / ms.astype(float) + avar_from_variogram(rest, ms)


def frame_avar_terms(noise: SensorNoise, tau_s: np.ndarray, f_r: float, f_u: float,
                     dup_fraction: float = 0.0) -> dict[str, np.ndarray]:
    """Expected overlapping AVAR (g²) of the *frame* record, term by term, at ``tau_s`` (s;
    rounded to whole frames, m = round(τ·f_r) ≥ 1)."""
    if f_r <= 0 or f_u <= 0:
        raise ValueError(f"rates must be positive, got f_r={f_r!r}, f_u={f_u!r} Hz")
    if not 0.0 <= dup_fraction < 0.5:
        raise ValueError(f"dup_fraction must be in [0, 0.5), got {dup_fraction!r}")
    ms = np.maximum(np.round(np.asarray(tau_s, dtype=float) * f_r), 1).astype(np.int64)
    small = ms <= LAG_CAP // 2
    m_cap = int(ms[small].max()) if small.any() else 1
    m_ref = min(int(ms.max()), LAG_CAP // 2)
    lags = np.arange(2 * max(m_cap, m_ref) + 1, dtype=float)
    out: dict[str, np.ndarray] = {}
    for name in TERMS:
        value = noise.get(name)
        res = np.zeros(ms.size)
        if value != 0.0:
            if small.any():
                res[small] = _term_avar(name, value, lags, ms[small], f_r, f_u, dup_fraction,
                                        noise.rho)
            if (~small).any():
                ref = _term_avar(name, value, lags, np.array([m_ref]), f_r, f_u, dup_fraction,
                                 noise.rho)[0]
                ratio = ref / float(sensor_avar(noise.only(name), np.array([m_ref / f_r]))[0])
                res[~small] = ratio * sensor_avar(noise.only(name), ms[~small] / f_r)
        out[name] = res
    return out


def frame_avar(noise: SensorNoise, tau_s: np.ndarray, f_r: float, f_u: float,
               dup_fraction: float = 0.0) -> np.ndarray:
    """Expected overlapping AVAR (g²) of the frame record at ``tau_s`` (s): sum of the terms."""
    parts = frame_avar_terms(noise, tau_s, f_r, f_u, dup_fraction)
    return np.sum(np.stack(list(parts.values())), axis=0)


def empirical_variogram(updates: np.ndarray, max_lag: int) -> np.ndarray:
    """γ̂(j) = ½·mean over n of (x_{n+j} − x_n)² of a sensor's own update record (g), at lags
    0 … ``max_lag`` (FFT; every pair used). The model-free form of the law: feed it to
    :func:`frame_avar_from_variogram` to predict the frame record of *this* sensor."""
    x = np.asarray(updates, dtype=float)
    x = x - x.mean()
    n = x.size
    if not 1 <= max_lag < n:
        raise ValueError(f"max_lag must be in [1, {n - 1}], got {max_lag}")
    size = 1 << math.ceil(math.log2(2 * n))
    spec = np.fft.rfft(x, size)
    acf = np.fft.irfft(spec * np.conj(spec), size)[: max_lag + 1]
    sq = np.concatenate(([0.0], np.cumsum(x * x)))
    j = np.arange(max_lag + 1)
    tails = (sq[n] - sq[j]) + sq[n - j]  # Σ x²_{n+j} + Σ x²_n over the n − j pairs
    return 0.5 * (tails - 2.0 * acf) / (n - j)


def frame_avar_from_variogram(gamma_u: np.ndarray, tau_s: np.ndarray, f_r: float,
                              f_u: float) -> np.ndarray:
    """Expected AVAR (g²) of the frame record at ``tau_s`` (s) from an update variogram
    ``gamma_u`` given at update lags 0 … L (L ≥ 2·m·f_u/f_r + 1 for the largest m = τ·f_r)."""
    ms = np.maximum(np.round(np.asarray(tau_s, dtype=float) * f_r), 1).astype(np.int64)
    lags = np.arange(2 * int(ms.max()) + 1, dtype=float) * (f_u / f_r)
    if lags[-1] + 1 >= gamma_u.size:
        raise ValueError(f"variogram up to lag {gamma_u.size - 1} too short (need "
                         f"{math.ceil(lags[-1]) + 1})")
    gamma_f = np.interp(lags, np.arange(gamma_u.size, dtype=float), gamma_u)
    return avar_from_variogram(gamma_f, ms)
