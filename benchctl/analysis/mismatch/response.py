"""What the IEEE 952 fit returns, on average, when fed the frame record's expected AVAR.

The fit (:func:`benchctl.analysis.fit.ieee952.fit_ieee952`) maximises the gamma likelihood of the
AVAR points, AVAR_i ~ μ_i·χ²_ν/ν, μ = Σ_j c_j·g_j(τ_i), c_j ≥ 0. For a record of many samples the
estimator converges to the maximiser of the *expected* log-likelihood, i.e. the same fit applied
to the expected AVAR curve d_i: Σ_i ν_i·(d_i − μ_i)·g_j(τ_i)/μ_i² = 0 for every free c_j > 0.
When the curve is the power-law model (the sensor's own record) this returns the true
coefficients; when it is distorted (hold: white AVAR low at short τ) it returns the biased
coefficients the fit will report — the law "as a function of the τ range".

Weights: ν_i is Greenhall's EDF of the overlapping AVAR for the noise type dominating the
expected curve at τ_i (:func:`benchctl.analysis.allan.edf.edf_greenhall`), with the fit's
systematic floor f: ν_eff = 1/(1/ν + f²/2). Solved by iteratively re-weighted non-negative least
squares (Fisher scoring); only the terms the real fit kept are fitted.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from scipy.optimize import nnls

from benchctl.analysis.allan.edf import edf_greenhall
from benchctl.analysis.fit.model import SYSTEMATIC_FLOOR, term_basis

#: power-law exponent α of the acceleration PSD of each term (EDF of its AVAR estimate)
ALPHA: dict[str, int] = {"Q": 2, "N": 0, "B": -1, "K": -2, "R": -2}
ITERATIONS = 60


def point_weights(parts: Mapping[str, np.ndarray], ms: np.ndarray, n_samples: int,
                  floor: float = SYSTEMATIC_FLOOR) -> np.ndarray:
    """ν_eff of each AVAR point: the EDF of the term that dominates ``parts`` (expected AVAR of
    each term, g²) at averaging factor ``ms`` in a record of ``n_samples``, with ``floor``."""
    names = list(parts)
    stack = np.stack([parts[n] for n in names])
    dom = np.argmax(stack, axis=0)
    nu = np.array([edf_greenhall(ALPHA[names[d]], n_samples + 1, int(m))
                   for d, m in zip(dom, ms, strict=True)])
    nu = np.where(np.isfinite(nu) & (nu > 0), nu, 1.0)
    return 1.0 / (1.0 / nu + floor**2 / 2.0)


def expected_fit(tau_s: np.ndarray, avar_g2: np.ndarray, weights: np.ndarray,
                 terms: Sequence[str]) -> dict[str, float]:
    """Coefficients (IEEE units, g-based) of ``terms`` maximising the gamma likelihood of the
    exact curve ``avar_g2`` at ``tau_s`` with EDF ``weights``; unfitted terms are absent."""
    tau = np.asarray(tau_s, dtype=float)
    d = np.asarray(avar_g2, dtype=float)
    if tau.size == 0 or tau.size != d.size or not terms:
        raise ValueError("expected_fit needs matching τ and AVAR points and at least one term")
    g = np.column_stack([term_basis(t, tau) for t in terms])
    mu = d.copy()
    c = np.zeros(len(terms))
    for _ in range(ITERATIONS):
        w = np.sqrt(weights) / mu
        a = g * w[:, None]
        norm = np.linalg.norm(a, axis=0)
        norm[norm == 0] = 1.0
        sol, _ = nnls(a / norm, d * w)
        new = sol / norm
        mu_new = np.maximum(g @ new, 1e-300)
        done = np.allclose(new, c, rtol=1e-10, atol=0.0)
        c, mu = new, mu_new
        if done:
            break
    return {t: float(np.sqrt(max(v, 0.0))) for t, v in zip(terms, c, strict=True)}


def fit_response(tau_s: np.ndarray, mu_g2: np.ndarray, weights: np.ndarray,
                 terms: Sequence[str], data_basis: np.ndarray) -> np.ndarray:
    """Linear map A (terms × columns) from data to fitted squared coefficients at a fixed point
    of the fit: c′ = (GᵀWG)⁻¹GᵀW·d with W = ν/μ² at the fitted curve ``mu_g2`` (the ML
    equations there are linear in the data d). ``data_basis`` (points × columns): the data
    produced per unit of each column (e.g. the frame AVAR of each sensor term), so
    E[c′] = A·c for sensor squared coefficients c."""
    tau = np.asarray(tau_s, dtype=float)
    g = np.column_stack([term_basis(t, tau) for t in terms])
    w = np.asarray(weights, dtype=float) / np.asarray(mu_g2, dtype=float) ** 2
    scale = np.sqrt(w @ g**2)  # column scaling keeps GᵀWG well conditioned
    gs = g / scale
    gtw = gs.T * w
    return np.linalg.solve(gtw @ gs, gtw @ np.asarray(data_basis, dtype=float)) / scale[:, None]
