"""The scaled chi-square (gamma) likelihood of AVAR points and its maximisation over
non-negative power-law coefficients: shared by the noise composition behind the intervals
(:mod:`benchctl.analysis.allan.mixture`) and the IEEE 952 fit (:mod:`benchctl.analysis.fit`).

Each AVAR point (g²) is modelled as AVAR_i ~ μ_i·χ²_ν/ν with μ = g θ (θ ≥ 0, g the basis of
the power-law terms at the points' τ) and ν_i its equivalent degrees of freedom.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.optimize import nnls


def nnls_box(a: np.ndarray, b: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """min ‖a x - b‖ subject to 0 ≤ x ≤ upper (NNLS, then clamp violators and re-solve)."""
    fixed = np.zeros(a.shape[1], dtype=bool)
    x = np.zeros(a.shape[1])
    for _ in range(a.shape[1] + 1):
        free = ~fixed
        rhs = b - a[:, fixed] @ upper[fixed]
        x_free = nnls(a[:, free], rhs)[0] if free.any() else np.zeros(0)
        x = np.where(fixed, upper, 0.0)
        x[free] = x_free
        over = free & (x > upper)
        if not over.any():
            return x
        fixed |= over
    return np.minimum(x, upper)


def gamma_loglik(d: np.ndarray, mu: np.ndarray, nu: np.ndarray) -> float:
    """Gamma (scaled chi-square) log-likelihood of AVAR points ``d`` with means ``mu`` (g²)
    and EDFs ``nu``, constants dropped."""
    return float(-0.5 * np.sum(nu * (np.log(mu) + d / mu)))


def gamma_irls(
    d: np.ndarray,
    g: np.ndarray,
    nu_of: Callable[[np.ndarray], np.ndarray],
    *,
    active: np.ndarray | None = None,
    upper: np.ndarray | None = None,
    weights: np.ndarray | None = None,
    iterations: int = 50,
) -> np.ndarray:
    """Maximum-likelihood θ (``active`` columns of ``g`` only; 0 ≤ θ ≤ ``upper``) for
    AVAR_i ~ μ_i·χ²_ν/ν, μ = g θ, by Fisher scoring (IRLS with bounded NNLS steps and step
    halving). ``nu_of(θ)`` gives the EDFs at the current θ (fixed or from the model itself);
    ``weights`` (0…1) multiply them. Starts from equal relative weights; stops when no
    coefficient moves by more than 1e-8 relative."""
    n_cols = g.shape[1]
    act = np.ones(n_cols, dtype=bool) if active is None else active
    hi = np.full(n_cols, np.inf) if upper is None else upper
    rw = np.ones(d.size) if weights is None else weights

    def mu_of(th: np.ndarray) -> np.ndarray:
        return np.maximum(g @ th, 1e-300)

    theta = np.zeros(n_cols)
    w0 = rw / d  # start: equal relative weights
    theta[act] = nnls_box(g[:, act] * w0[:, None], rw, hi[act])
    mu = mu_of(theta)
    for _ in range(iterations):
        cur = nu_of(theta) * rw
        w = np.sqrt(cur / 2.0) / mu
        new = np.zeros_like(theta)
        new[act] = nnls_box(g[:, act] * w[:, None], d * w, hi[act])
        ll0 = gamma_loglik(d, mu, cur)
        for _half in range(12):  # step halving keeps the likelihood from decreasing
            if gamma_loglik(d, mu_of(new), cur) >= ll0 - 1e-12 * abs(ll0):
                break
            new = 0.5 * (new + theta)
        done = bool(np.all(np.abs(new - theta) <= 1e-8 * np.abs(theta)))
        theta, mu = new, mu_of(new)
        if done:
            break
    return theta
