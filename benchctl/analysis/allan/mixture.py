"""The noise composition behind the Allan intervals: the AVAR of a record decomposed into
the power-law kernels (white PM Q, white FM N, flicker FM B, random-walk FM K) and a rate
ramp R, and the EDF, skewness and dominant type of that mixture at every τ.

Sample units (τ0 = 1 sample): a coefficient vector c = (c_Q, c_N, c_B, c_K, c_R) gives
E[AVAR(m)] = Σ_p c_p μ_p(m) with μ_p the exact means of the unit kernels
(:func:`benchctl.analysis.allan.edf.kernel_moments`: 3/m², 1/m, ≈ 2 ln 2/π, m/3 + 1/(6m))
and μ_R = m²/2. In IEEE 952 units c_p = (Q² fs², N² fs, B², K²/fs, R²/fs²) (g² in every
case). The ramp is deterministic: it adds to the mean but not to the variance, so a point
it dominates is given the relative scatter of the noise there (the convention of the IEEE 952
fit, :mod:`benchctl.analysis.fit`).
"""

from __future__ import annotations

import numpy as np

from benchctl.analysis.allan.edf import (
    KERNELS,
    chi2_skew,
    kernel_moments,
    mixture_moments,
    nu_eff,
)
from benchctl.analysis.allan.gamma import gamma_irls

TERMS: tuple[str, ...] = (*KERNELS, "R")
"""Composition terms: the kernels Q, N, B, K and the rate ramp R."""
ALPHA_OF_KERNEL: dict[str, int] = {"Q": 2, "N": 0, "B": -1, "K": -2}
TAU0_EXPONENT: dict[str, int] = {"Q": -2, "N": -1, "B": 0, "K": 1, "R": 2}
"""Sample-unit coefficient = IEEE squared coefficient × τ0^exponent (τ0 = 1/fs in s)."""
SYSTEMATIC_FLOOR = 0.02
"""Stated minimum systematic relative error of each AVAR point (2 % in AVAR, 1 % in ADEV:
EDF/kernel approximations); added in quadrature, ν_eff = 1/(1/ν + f²/2). The composition
uses it so that the points with the largest EDF (shortest τ) cannot pin it alone."""


def unit_means(ms: np.ndarray, n_samples: int) -> np.ndarray:
    """E[AVAR(m)] (points × :data:`TERMS`) for unit sample-unit coefficients."""
    rows = [np.append(kernel_moments(int(n_samples), int(m)).mean, 0.5 * float(m) ** 2)
            for m in ms]
    return np.array(rows).reshape(len(rows), len(TERMS))


def _noise_edf(c: np.ndarray, means: np.ndarray, var_basis: np.ndarray) -> np.ndarray:
    """EDF 2 E[noise AVAR]²/Var of the noise part of ``c`` at each point (≥ 1)."""
    cn = c[: len(KERNELS)]
    mean = means[:, : len(KERNELS)] @ cn
    var = np.einsum("p,ipq,q->i", cn, var_basis, cn)
    edf = np.where(var > 0, 2.0 * mean**2 / np.maximum(var, 1e-300), 1e12)
    return np.maximum(edf, 1.0)


def fit_composition(
    avar: np.ndarray,
    ms: np.ndarray,
    n_samples: int,
    *,
    allow_pm: bool = True,
    use: np.ndarray | None = None,
    floor: float = SYSTEMATIC_FLOOR,
) -> np.ndarray:
    """Sample-unit coefficients (:data:`TERMS`) of the power-law mixture that best describes
    the AVAR points ``avar`` (g²) at factors ``ms``: maximum likelihood for AVAR_i ~
    μ_i·χ²_ν/ν with every coefficient ≥ 0 (:func:`benchctl.analysis.allan.gamma.gamma_irls`),
    ν_i the mixture's own EDF at the point with the systematic ``floor``. No term is tested
    for support: this composition only sets the EDF and the interval shape. ``use`` selects
    the points (default: every positive finite one); ``allow_pm=False`` leaves Q out. With no
    usable point: white FM of unit coefficient."""
    ms = np.asarray(ms, dtype=np.int64)
    ok = np.isfinite(avar) & (avar > 0)
    if use is not None:
        ok &= use
    c = np.zeros(len(TERMS))
    if not ok.any():
        c[KERNELS.index("N")] = 1.0
        return c
    d = np.asarray(avar, dtype=float)[ok]
    means = unit_means(ms[ok], n_samples)
    var_basis = np.array([kernel_moments(int(n_samples), int(m)).var for m in ms[ok]])
    cols = np.array([t != "Q" or allow_pm for t in TERMS])
    scale = np.ones(len(TERMS))
    scale[cols] = np.min(d[:, None] / np.maximum(means[:, cols], 1e-300), axis=0)
    g = means * scale

    def nu_of(theta: np.ndarray) -> np.ndarray:
        return nu_eff(_noise_edf(theta * scale, means, var_basis), floor)

    theta = gamma_irls(d, g, nu_of, active=cols)
    c = theta * scale
    if not np.any(c[: len(KERNELS)] > 0):  # a pure ramp: give its scatter a white shape
        c[KERNELS.index("N")] = 1e-12 * float(np.min(d)) * float(ms[ok][0])
    return c


def to_ieee(c: np.ndarray, fs_hz: float) -> dict[str, float]:
    """Sample-unit coefficients → IEEE 952 squared coefficients (Q² g²s², N² g²/Hz, B² g²,
    K² g²/s, R² g²/s²)."""
    return {t: float(c[j]) * fs_hz ** TAU0_EXPONENT[t] for j, t in enumerate(TERMS)}


def mixture_statistics(
    c: np.ndarray, ms: np.ndarray, n_samples: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(E[AVAR] g², EDF, skewness, dominant α) of the mixture ``c`` at each factor of ``ms``.

    EDF = 2 E[noise]²/Var[noise] (exact sums for the mixture, the ramp adding no variance);
    skewness from :func:`benchctl.analysis.allan.edf.mixture_moments`, that of χ²_EDF where
    none is known; α of the kernel carrying the largest share of the noise AVAR (0 white FM,
    -1 flicker FM, -2 random-walk FM, +2 white PM)."""
    cn = np.asarray(c[: len(KERNELS)], dtype=float)
    means = unit_means(np.asarray(ms), n_samples)
    mean = means @ c
    edf = np.empty(len(ms))
    skew = np.empty(len(ms))
    for i, m in enumerate(ms):
        mu, var, sk = mixture_moments(cn, int(n_samples), int(m))
        edf[i] = max(1.0, 2.0 * mu * mu / var) if var > 0 else 1e12
        skew[i] = float(chi2_skew(edf[i])) if sk is None else sk
    share = means[:, : len(KERNELS)] * cn
    alpha = np.array([ALPHA_OF_KERNEL[KERNELS[j]] for j in np.argmax(share, axis=1)],
                     dtype=np.int64)
    return mean, edf, skew, alpha
