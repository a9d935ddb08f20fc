"""The distribution of one Welch bin of Gaussian noise, for thresholds far in its tail.

A Welch bin over K overlapping segments, divided by its expectation, is X = Σ_j c_j·E_j with
independent E_j ~ Exp(1) and c_j the eigenvalues of the segments' coefficient correlation
matrix (Toeplitz, entries ρ(m, 0) of :mod:`benchctl.analysis.spectrum.edf`) divided by K:
c_j = (1 + 2 Σ_m ρ(m)·cos(m·θ_j))/K, θ_j = jπ/(K + 1) (exact for overlaps ≤ 50 %, where only
neighbouring segments overlap; Szegő's approximation above), normalised to Σ c_j = 1. A Gamma
law with the same mean and variance has a much lighter tail (its rate is ν/2 ≈ 0.95·K where
X's is 1/max c ≈ 0.75·K at Hann 50 %), so thresholds at per-bin tails of 10⁻⁶ come from the
Lugannani–Rice saddlepoint approximation of X's survival function instead (relative error of
a few % in the tail). For K > :data:`GROUPS` the c_j are pooled into that many groups of equal
width (multiplicity kept).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy.special import ndtr

from benchctl.analysis.spectrum.edf import correlation_table

GROUPS = 64


@lru_cache(maxsize=16)
def bin_eigenweights(
    window: str, nperseg: int, noverlap: int, n_segments: int,
) -> tuple[np.ndarray, np.ndarray]:
    """(c, multiplicity) of X = Σ c_j E_j for one Welch bin (module docstring); Σ c·mult = 1."""
    k = max(1, int(n_segments))
    rho = np.sqrt(correlation_table(window, int(nperseg), int(noverlap))[:, 0])
    theta = math.pi * np.arange(1, k + 1) / (k + 1)
    lam = np.ones(k)
    for m in range(1, min(rho.size, k)):
        lam += 2.0 * rho[m] * np.cos(m * theta)
    c = lam / lam.sum()
    mult = np.ones(k)
    if k > GROUPS:
        edges = np.linspace(c.min(), c.max(), GROUPS + 1)
        g = np.clip(np.searchsorted(edges, c, side="right") - 1, 0, GROUPS - 1)
        mult = np.bincount(g, minlength=GROUPS).astype(float)
        c = np.bincount(g, weights=c, minlength=GROUPS)
        ok = mult > 0
        c, mult = c[ok] / mult[ok], mult[ok]
    c.setflags(write=False)
    mult.setflags(write=False)
    return c, mult


@lru_cache(maxsize=16)
def survival_table(
    window: str, nperseg: int, noverlap: int, n_segments: int,
) -> tuple[np.ndarray, np.ndarray]:
    """(x, log P(X > x)) of one Welch bin on a grid from the mean to P ≈ 10⁻³⁰ (for
    :func:`bin_survival`)."""
    c, mult = bin_eigenweights(window, nperseg, noverlap, n_segments)
    # beyond P ≈ 1e-30 both in the exponential (rate 1/c_max) and the Gaussian regime
    x_top = 1.0 + 80.0 * float(c.max()) + 15.0 * math.sqrt(float(np.sum(mult * c * c)))
    x = 1.0 + (x_top - 1.0) * np.linspace(0.0, 1.0, 401) ** 2
    log_s = np.log(np.maximum(_saddlepoint(x, c, mult), 1e-300))
    x.setflags(write=False)
    log_s.setflags(write=False)
    return x, log_s


def bin_survival(x: np.ndarray, window: str, nperseg: int, noverlap: int,
                 n_segments: int) -> np.ndarray:
    """P(X > x) of one Welch bin (X = PSD / its expectation), interpolated in log P."""
    grid, log_s = survival_table(window, nperseg, noverlap, n_segments)
    return np.exp(np.interp(np.asarray(x, dtype=float), grid, log_s))


def _saddlepoint(x: np.ndarray, c: np.ndarray, mult: np.ndarray) -> np.ndarray:
    """P(X > x) for X = Σ mult_j·(c_j·E_j) at x > 1 (the mean) by the Lugannani–Rice
    saddlepoint formula; x ≤ 1.05 gives the normal approximation."""
    x = np.atleast_1d(np.asarray(x, dtype=float))
    c_max = float(c.max())
    # solve K'(t) = Σ m c /(1 − c t) = x for t in (0, 1/c_max): bisection on log(1 − c_max t)
    lo = np.full(x.shape, math.log(1e-15))
    hi = np.zeros(x.shape)
    cc = c[None, :]
    for _ in range(64):
        mid = 0.5 * (lo + hi)
        t = (1.0 - np.exp(mid)) / c_max
        k1 = np.sum(mult * cc / (1.0 - cc * t[:, None]), axis=1)
        too_far = k1 > x  # t too large: move the gap up
        lo = np.where(too_far, mid, lo)
        hi = np.where(too_far, hi, mid)
    t = (1.0 - np.exp(0.5 * (lo + hi))) / c_max
    one = 1.0 - cc * t[:, None]
    k0 = -np.sum(mult * np.log(one), axis=1)
    k2 = np.sum(mult * (cc / one) ** 2, axis=1)
    w = np.sqrt(np.maximum(2.0 * (t * x - k0), 1e-300))
    u = t * np.sqrt(k2)
    phi = np.exp(-0.5 * w * w) / math.sqrt(2.0 * math.pi)
    with np.errstate(divide="ignore", invalid="ignore"):
        lr = 1.0 - ndtr(w) + phi * (1.0 / u - 1.0 / w)
    var = float(np.sum(mult * c * c))
    normal = 1.0 - ndtr((x - 1.0) / math.sqrt(var))
    return np.where(x > 1.05, np.clip(lr, 0.0, 1.0), normal)
