"""Delay and bandwidth of a filter, measured on synthetic inputs (:func:`filter_response`).

The input is white noise of density N (g/√Hz, IEEE 952: per-sample σ = N·√fs) plus an
acceleration random walk K (g/√s), seeded. Adaptive (RLS, LMS) and non-linear (wavelet
thresholding) filters have no fixed transfer function: what is measured is their response *at
that input level*, so pass the record's own N and K (the defaults are an ADXL346-like
2e-4 g/√Hz and 1e-5 g/√s).

* **Transfer function** (best linear approximation): H(f) = P_xy/P_xx (Welch, Hann, 50 %
  overlap) between input and output after the start-up quarter of the record. ``gain`` = |H|,
  ``group_delay_s`` = -dφ/dω, ``bandwidth_3db_hz`` = the first frequency where |H|² falls to
  ½ of its low-frequency value (None: not within Nyquist).
* **Noise spectrum**: ``asd_ratio`` = √(P_yy/P_xx), what the filter does to the noise ASD;
  ``noise_bandwidth_hz`` = ∫ P_yy/P_xx df (fs/2 for the identity): the white-noise rms is
  reduced by √(noise_bandwidth / (fs/2)).
* **Step response**: a step of ``step_g`` (default 10 per-sample σ) is added to the same noise
  at 13/16 of the record; response = (f(x + step) - f(x)) / step_g, so the
  noise cancels exactly for linear filters and approximately for the others.
  ``step_delay_s`` = 50 % crossing, ``rise_time_s`` = 10 → 90 %; t = 0 is the step edge,
  half a sample before the first stepped sample (the identity's 50 % crossing is at 0).
  ``delay_s`` = Σ (u - s/s∞)/fs over the response (u the unit step, s∞ its final value): the
  group delay at DC, exact for a linear filter ((1-G)/G samples for a one-pole).
* **Allan deviation**: ``adev_ratio`` = ADEV(output)/ADEV(input) at octave ``tau_s``;
  ``tau_unchanged_s`` = the τ from which on the ratio stays within ``ADEV_TOLERANCE`` (2 %)
  of 1 (noise terms fitted from that τ on are those the filter leaves alone), and
  ``tau_settled_s`` = the τ from which on it stays within 2 % of its value at the longest τ,
  ``adev_ratio_settled`` (:func:`settled_from`; at least :data:`SETTLED_POINTS` octaves): the
  filter's *settling* in the ADEV — from there on the output's ADEV is the input's times a
  constant, so a power law again. The same as ``tau_unchanged_s`` for a filter that passes DC;
  None when the ratio has not settled within the synthetic record.

For the Kalman filter ``analytic`` also gives the closed-form steady-state values
(kalman.steady_response), which the measurement reproduces (tests).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import signal
from scipy.integrate import trapezoid

from benchctl.analysis._base import Result
from benchctl.analysis.allan.deviation import allan
from benchctl.analysis.filters.apply import apply_filter
from benchctl.analysis.filters.kalman import kalman_noise, steady_response
from benchctl.analysis.filters.spec import (
    FILTER_ADAPTER,
    KalmanSpec,
    LmsSpec,
    RlsSpec,
    WaveletSpec,
    filter_label,
)

MAX_POINTS = 2048
ADEV_TOLERANCE = 0.02
#: octave τ points at the long end that must agree (within ADEV_TOLERANCE) to call it settled
SETTLED_POINTS = 3


@dataclass(frozen=True)
class FilterResponse(Result):
    """Measured response of one filter (see module docstring). Times in s, frequencies in Hz;
    ``step_t_s`` is relative to the step (negative: before it)."""

    name: str
    label: str
    rate_hz: float
    causal: bool
    lti: bool
    method: str
    n_samples: int
    input_white_g_rthz: float
    input_random_walk_g_rts: float
    step_g: float
    freq_hz: np.ndarray
    gain: np.ndarray
    asd_ratio: np.ndarray
    group_delay_s: np.ndarray
    bandwidth_3db_hz: float | None
    noise_bandwidth_hz: float
    delay_s: float | None
    tau_s: np.ndarray
    adev_ratio: np.ndarray
    tau_unchanged_s: float | None
    step_t_s: np.ndarray
    step_response: np.ndarray
    step_delay_s: float | None
    rise_time_s: float | None
    analytic: dict[str, float] | None
    tau_settled_s: float | None = None
    adev_ratio_settled: float | None = None


def _crossing(t: np.ndarray, s: np.ndarray, level: float) -> float | None:
    """First time s reaches ``level`` (linear interpolation), searching from t ≥ earliest."""
    idx = np.flatnonzero(s >= level)
    if idx.size == 0:
        return None
    i = int(idx[0])
    if i == 0:
        return float(t[0])
    s0, s1 = s[i - 1], s[i]
    return float(t[i - 1] + (level - s0) / (s1 - s0) * (t[i] - t[i - 1]))


def _thin(*arrays: np.ndarray, points: int = MAX_POINTS) -> list[np.ndarray]:
    n = arrays[0].size
    if n <= points:
        return list(arrays)
    idx = np.unique(np.round(np.linspace(0, n - 1, points)).astype(np.int64))
    return [a[idx] for a in arrays]


def _pow2(x: float) -> int:
    return 1 << max(0, math.ceil(math.log2(max(x, 1.0))))


def _memory_samples(model: Any, sigma: float, analytic: dict[str, float] | None,
                    fs: float) -> float:
    """Rough memory of the filter in samples (sizes the synthetic record)."""
    if analytic is not None:
        t = analytic["time_constant_s"]
        return t * fs if math.isfinite(t) else 1e9
    if isinstance(model, RlsSpec | LmsSpec) and model.order == 0:
        return 1.0
    if isinstance(model, RlsSpec):
        return 1.0 / (1.0 - model.lam) if model.lam < 1.0 else 1e9
    if isinstance(model, LmsSpec):
        if model.mu <= 0.0:
            return 1e9
        ratio = (sigma / model.bias_g) ** 2 if model.bias_g > 0 else 1.0
        return (1.0 + model.order * ratio) / model.mu
    if isinstance(model, WaveletSpec):
        return 2.0 ** (model.level or 16)
    return 1.0


def _step(s_full: np.ndarray, n_step: int, pre: int, fs: float) -> dict[str, Any]:
    """Step-response metrics of the differential response ``s_full``."""
    t_full = (np.arange(n_step - pre, s_full.size) - n_step + 0.5) / fs  # 0 = the step edge
    s_win = s_full[n_step - pre :]
    t50 = _crossing(t_full, s_win, 0.5)
    t10, t90 = _crossing(t_full, s_win, 0.1), _crossing(t_full, s_win, 0.9)
    rise = t90 - t10 if t10 is not None and t90 is not None else None
    tail = s_win[-max(1, s_win.size // 10) :]
    final = float(np.mean(tail))
    unit = (t_full > 0).astype(float)
    delay = float(np.sum(unit - s_win / final) / fs) if final > 0 else None
    scale_t = max(abs(t50 or 0.0), rise or 0.0, abs(delay or 0.0), 1.0 / fs)
    keep = (t_full >= -min(pre / fs, max(8.0 * scale_t, 32.0 / fs))) & (
        t_full <= max(16.0 * scale_t, 64.0 / fs))
    t, s = _thin(t_full[keep], s_win[keep])
    return {"t": t, "s": s, "t50": t50, "rise": rise, "delay": delay, "scale_t": scale_t}


def _cross_spectra(x: np.ndarray, y: np.ndarray, nper: int
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Welch auto/cross spectra of x and y (Hann, 50 % overlap, segment means removed), up
    to a common scale (only ratios are used), bins 0 … nper/2."""
    win = signal.get_window("hann", nper)
    step = nper // 2
    starts = np.arange(0, x.size - nper + 1, step)
    pxx = np.zeros(nper // 2 + 1)
    pyy = np.zeros(nper // 2 + 1)
    pxy = np.zeros(nper // 2 + 1, dtype=complex)
    batch = max(1, (1 << 20) // nper)
    for b in range(0, starts.size, batch):
        idx = starts[b : b + batch, None] + np.arange(nper)[None, :]
        fx = np.fft.rfft((x[idx] - x[idx].mean(axis=1, keepdims=True)) * win, axis=1)
        fy = np.fft.rfft((y[idx] - y[idx].mean(axis=1, keepdims=True)) * win, axis=1)
        pxx += np.sum(np.abs(fx) ** 2, axis=0)
        pyy += np.sum(np.abs(fy) ** 2, axis=0)
        pxy += np.sum(np.conj(fx) * fy, axis=0)
    return pxx, pyy, pxy


def _spectra(xa: np.ndarray, ya: np.ndarray, fs: float, nper: int) -> dict[str, Any]:
    pxx, pyy, pxy = _cross_spectra(xa, ya, nper)
    f = np.fft.rfftfreq(nper, 1.0 / fs)
    f, pxx, pyy, pxy = f[1:], pxx[1:], pyy[1:], pxy[1:]
    h = pxy / pxx
    gain = np.abs(h)
    gd = -np.gradient(np.unwrap(np.angle(h)), 2.0 * np.pi * f)
    ref = float(np.mean(gain[: min(3, gain.size)]))
    below = np.flatnonzero(gain**2 <= 0.5 * ref**2)
    bw: float | None = None
    if below.size:
        i = int(below[0])
        if i == 0:
            bw = float(f[0])
        else:
            g0, g1 = gain[i - 1] ** 2, gain[i] ** 2
            bw = float(f[i - 1] + (0.5 * ref**2 - g0) / (g1 - g0) * (f[i] - f[i - 1]))
    ratio = pyy / pxx
    enbw = float(trapezoid(ratio, f) + ratio[0] * f[0])
    return {"f": f, "gain": gain, "gd": gd, "bw": bw, "ratio": ratio, "enbw": enbw}


def settled_from(tau_s: np.ndarray, ratio: np.ndarray, tolerance: float = ADEV_TOLERANCE,
                 points: int = SETTLED_POINTS) -> tuple[float | None, float | None]:
    """(τ in s from which on ``ratio`` (ADEV out/in at ascending ``tau_s``) stays within
    ``tolerance`` (relative) of its value at the longest τ, that value). (None, value) when
    fewer than ``points`` τ at the long end agree — still changing at the end of the record;
    (None, None) without ``points`` finite positive ratios. Non-finite ratios are skipped."""
    tau, r = np.asarray(tau_s, dtype=float), np.asarray(ratio, dtype=float)
    ok = np.isfinite(r) & (r > 0) & np.isfinite(tau)
    tau, r = tau[ok], r[ok]
    if r.size < points:
        return None, None
    ref = float(r[-1])
    bad = np.flatnonzero(np.abs(r / ref - 1.0) > tolerance)
    first = int(bad[-1]) + 1 if bad.size else 0
    if r.size - first < points:
        return None, ref
    return float(tau[first]), ref


def _adev(xa: np.ndarray, ya: np.ndarray, fs: float) -> dict[str, Any]:
    ax = allan(xa, fs, grid="octave")
    ay = allan(ya, fs, grid="octave")
    ratio = ay.adev_g / ax.adev_g
    bad = np.flatnonzero(np.abs(ratio - 1.0) > ADEV_TOLERANCE)
    if bad.size == 0:
        tau_ok: float | None = float(ax.tau_s[0]) if ax.tau_s.size else None
    elif int(bad[-1]) + 1 < ax.tau_s.size:
        tau_ok = float(ax.tau_s[int(bad[-1]) + 1])
    else:
        tau_ok = None
    settled, final = settled_from(ax.tau_s, ratio)
    return {"tau": ax.tau_s, "ratio": ratio, "unchanged": tau_ok, "settled": settled,
            "final": final}


def filter_response(
    spec: Any,
    rate_hz: float,
    *,
    n_g_rthz: float = 2e-4,
    k_g_rts: float = 1e-5,
    step_g: float | None = None,
    n_samples: int | None = None,
    seed: int = 0,
) -> FilterResponse:
    """Measure delay, bandwidth, noise bandwidth, step response and ADEV ratio of ``spec``.

    ``rate_hz``: sample rate (Hz). ``n_g_rthz``/``k_g_rts``: white density N (g/√Hz) and
    random walk K (g/√s) of the synthetic input (also the N, K a ``from_fit`` Kalman filter
    is designed from); ``step_g``: step height (g; default 10·N·√fs, the per-sample σ × 10);
    ``n_samples``: record length (default ≥ 2^18 and ≥ 1024 filter memories, at most 2^22).
    """
    model = spec if hasattr(spec, "model_dump") else FILTER_ADAPTER.validate_python(spec)
    fs = float(rate_hz)
    terms = {"N": n_g_rthz, "K": k_g_rts}
    sigma = n_g_rthz * math.sqrt(fs)
    analytic = None
    if isinstance(model, KalmanSpec):
        analytic = steady_response(*kalman_noise(model, fs, terms), fs)
    if n_samples is None:
        memory = _memory_samples(model, sigma, analytic, fs)
        n_samples = min(max(1 << 18, _pow2(1024.0 * memory)), 1 << 22)
    rng = np.random.default_rng(seed)
    x = sigma * rng.standard_normal(n_samples)
    if k_g_rts > 0:
        x += np.cumsum(k_g_rts / math.sqrt(fs) * rng.standard_normal(n_samples))
    amp = float(step_g) if step_g is not None else 10.0 * sigma
    if amp <= 0:
        raise ValueError("step_g must be positive")
    skip = n_samples // 4
    n_step = skip + 3 * (n_samples - skip) // 4
    y0 = apply_filter(model, x, fs, noise_terms=terms)
    xs = x.copy()
    xs[n_step:] += amp
    y1 = apply_filter(model, xs, fs, noise_terms=terms)
    st = _step((y1.samples_g - y0.samples_g) / amp, n_step,
               min(n_step - skip, n_samples - n_step), fs)
    xa, ya = x[skip:], y0.samples_g[skip:]
    nper = int(min(max(_pow2(64.0 * st["scale_t"] * fs), 4096), max(xa.size // 8, 16)))
    sp = _spectra(xa, ya, fs, nper)
    ad = _adev(xa, ya, fs)
    lti = isinstance(model, KalmanSpec) or y0.identity
    method = ("measured: Welch cross-spectrum, differential step response and ADEV ratio on "
              f"{n_samples} synthetic samples (white {n_g_rthz:.3g} g/√Hz + random walk "
              f"{k_g_rts:.3g} g/√s, seed {seed})")
    if not lti:
        method += "; adaptive/non-linear filter: the response holds at this input level only"
    ft, gt, at, dt = _thin(sp["f"], sp["gain"], np.sqrt(sp["ratio"]), sp["gd"])
    return FilterResponse(
        name=model.name, label=filter_label(model), rate_hz=fs, causal=y0.causal, lti=lti,
        method=method, n_samples=n_samples, input_white_g_rthz=n_g_rthz,
        input_random_walk_g_rts=k_g_rts, step_g=amp, freq_hz=ft, gain=gt, asd_ratio=at,
        group_delay_s=dt, bandwidth_3db_hz=sp["bw"], noise_bandwidth_hz=sp["enbw"],
        delay_s=st["delay"], tau_s=ad["tau"], adev_ratio=ad["ratio"],
        tau_unchanged_s=ad["unchanged"], step_t_s=st["t"], step_response=st["s"],
        step_delay_s=st["t50"], rise_time_s=st["rise"], analytic=analytic,
        tau_settled_s=ad["settled"], adev_ratio_settled=ad["final"],
    )
