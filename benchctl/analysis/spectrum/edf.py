"""Equivalent degrees of freedom (EDF) of Welch PSD estimates: one bin, and a mean over bins.

For Gaussian noise whose spectrum is smooth on the scale of a few bins, the windowed DFT
coefficient X_{k,b} of segment k at bin b has the correlation

    ρ(m, Δb) = Σ_t w_t·w_{t−d}·e^{−2πi·Δb·t/N} / Σ_t w_t²,   d = m·(nperseg − noverlap)

with the coefficient m segments and Δb bins away (zero once d ≥ N = nperseg). The Welch
periodograms |X|² then have the covariance S_b·S_b'·|ρ(m, Δb)|² (S: the true PSD), so the mean
of the Welch PSD over a set of bins (each the mean over K segments) has

    E = Σ_b S_b / B,   Var = Σ_m (K − |m|) Σ_{b,b'} S_b S_b' |ρ(m, b'−b)|² / (K·B)²

and the EDF ν = 2·E²/Var (Satterthwaite): the estimate is ≈ E·χ²_ν/ν. One bin with K segments
gives Welch's ν = 2K / (1 + 2 Σ_{m≥1} (1 − m/K) ρ(m, 0)²) (≈ 1.89·K for Hann at 50 %); K = 1 and one
bin gives ν = 2 (an exponential). Bins next to 0 Hz and Nyquist also correlate with their
negative-frequency images; that is left out (the density band starts above 0 Hz).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.signal import get_window

#: bin lags |Δb| kept in the correlation table (Hann: |ρ(0, Δb)|² = 4/9, 1/36, 0 for 1, 2, ≥ 3)
MAX_LAG_BINS = 16


@lru_cache(maxsize=16)
def correlation_table(window: str, nperseg: int, noverlap: int) -> np.ndarray:
    """|ρ(m, Δb)|² for segment lags m = 0… (while overlapping) and Δb = 0…:data:`MAX_LAG_BINS`
    (rows m, columns Δb); read-only."""
    w = get_window(window, nperseg).astype(float)
    e2 = float(np.dot(w, w))
    step = max(1, nperseg - noverlap)
    rows = []
    for m in range(0, nperseg // step + 1):
        d = m * step
        if d >= nperseg:
            break
        g = np.zeros(nperseg)
        g[d:] = w[d:] * w[: nperseg - d]
        spec = np.fft.rfft(g)[: MAX_LAG_BINS + 1]
        row = np.zeros(MAX_LAG_BINS + 1)
        row[: spec.size] = np.abs(spec) ** 2 / e2**2
        rows.append(row)
    out = np.array(rows)
    out.setflags(write=False)
    return out


def welch_bin_dof(window: str, nperseg: int, noverlap: int, n_segments: int) -> float:
    """EDF ν of one Welch bin averaged over ``n_segments`` (module docstring)."""
    k = max(1, int(n_segments))
    rho2 = correlation_table(window, int(nperseg), int(noverlap))[:, 0]
    m = np.arange(min(k, rho2.size))
    weights = np.where(m == 0, 1.0, 2.0) * (k - m) / k
    return 2.0 * k / float(np.dot(weights, rho2[: m.size]))


def bin_correlation_factor(window: str, nperseg: int, noverlap: int, n_segments: int) -> float:
    """1 + 2·Σ_{Δb≥1} Corr(P_b, P_{b+Δb}) of the Welch PSD's bins (white noise): the number
    of bins that carry the information of one independent bin (≈ 1.94 for Hann)."""
    k = max(1, int(n_segments))
    rho2 = correlation_table(window, int(nperseg), int(noverlap))
    m = np.arange(min(k, rho2.shape[0]))
    per_lag = (np.where(m == 0, 1.0, 2.0) * (k - m)) @ rho2[: m.size]
    return float((per_lag[0] + 2.0 * per_lag[1:].sum()) / per_lag[0])


def band_mean_dof(
    window: str, nperseg: int, noverlap: int, n_segments: int, weights: np.ndarray,
) -> float:
    """EDF ν of the mean of the Welch PSD over the bins with a positive ``weights`` entry.

    ``weights``: the (smooth) true PSD S_b at consecutive bins (e.g. those of a band), 0 at
    bins left out of the mean (any unit: ν is scale-free). White noise over B contiguous bins
    at Hann 50 %: ν ≈ 1.03·B for one segment, ≈ 0.99·B·K for 2 and → 0.95·B·K for many segments (the
    neighbouring bins' correlation, 4/9 at one bin, and the overlap).
    """
    s = np.asarray(weights, dtype=float)
    total = float(s.sum())
    if not total > 0:
        raise ValueError("no bins to average")
    k = max(1, int(n_segments))
    rho2 = correlation_table(window, int(nperseg), int(noverlap))
    n_lag = min(MAX_LAG_BINS + 1, s.size)
    c = np.array([float(np.dot(s[: s.size - j], s[j:])) for j in range(n_lag)])
    c_sym = c * np.where(np.arange(n_lag) == 0, 1.0, 2.0)  # Δb and −Δb
    m = np.arange(min(k, rho2.shape[0]))
    seg = np.where(m == 0, 1.0, 2.0) * (k - m) / k**2  # m and −m
    var = float(seg @ rho2[: m.size, :n_lag] @ c_sym)
    return 2.0 * total**2 / var
