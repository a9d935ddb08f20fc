"""The IEEE 952 fit's machinery: the chi-square (gamma) likelihood of the AVAR points, the
systematic floor, likelihood-ratio support statistics with the τ-to-τ correlation, backward
elimination, the contradiction test and the robust adequacy check (see
:mod:`benchctl.analysis.fit.ieee952`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import chdtri

from benchctl.analysis.allan.deviation import AllanResult
from benchctl.analysis.allan.edf import KERNELS, avar_cov_basis
from benchctl.analysis.allan.gamma import gamma_irls, gamma_loglik
from benchctl.analysis.allan.limits import avar_limits, sidak_risk
from benchctl.analysis.fit.model import (
    CONTRADICTION_FLOOR,
    CONTRADICTION_POINT,
    CONTRADICTION_RISK,
    ENVELOPE_RISK,
    GOF_THRESHOLD,
    LR_CLIP,
    OUTLIER_Z,
    SUPPORT_THRESHOLD,
    SYSTEMATIC_FLOOR,
    term_basis,
)


@dataclass
class FitProblem:
    """AVAR points of one fit (arrays over the points in use) and the model basis."""

    names: list[str]
    tau: np.ndarray  # s
    d: np.ndarray  # measured AVAR, g²
    edf: np.ndarray  # EDF of the points (AllanResult, identified noise type)
    g: np.ndarray  # IEEE basis times the coefficient scale, (points, terms)
    scale: np.ndarray  # coefficient scale per term (its own g²-based unit)
    kernel_c: np.ndarray  # (terms, kernels): coefficient → covariance-kernel amplitude
    basis: np.ndarray  # covariance basis (kernels, kernels, points, points), g⁴ per unit²
    floor: float = SYSTEMATIC_FLOOR  # systematic floor of the envelope
    env: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # (d, edf, g) of all points
    env_tau: np.ndarray | None = None  # τ (s) of the points of ``env``

    def subset(self, keep: np.ndarray) -> FitProblem:
        """The kept points; the envelope still uses every point of the fit range."""
        return FitProblem(self.names, self.tau[keep], self.d[keep], self.edf[keep],
                        self.g[keep], self.scale, self.kernel_c,
                        self.basis[:, :, keep][:, :, :, keep], self.floor,
                        self.env if self.env is not None else (self.d, self.edf, self.g),
                        self.env_tau if self.env_tau is not None else self.tau)

    def upper(self) -> np.ndarray:
        """Envelope (scaled units): no term alone above the simultaneous upper limit of any
        point in the fit range (excluded points included): the data's simultaneous
        1 - :data:`ENVELOPE_RISK` upper limits (Šidák over the points, chi-square on each
        point's EDF with the systematic floor: :func:`benchctl.analysis.allan.limits.
        avar_limits`) — a correct model exceeds one of them in ≤ 1 % of records."""
        d, edf, g = self.env if self.env is not None else (self.d, self.edf, self.g)
        _, hi = avar_limits(d, edf, sidak_risk(ENVELOPE_RISK, d.size), self.floor,
                            upper_only=True)
        return np.min(hi[:, None] / g, axis=0)

    def mu(self, theta: np.ndarray) -> np.ndarray:
        return np.maximum(self.g @ theta, 1e-300)

    def cov(self, theta: np.ndarray, floor: float) -> np.ndarray:
        """AVAR covariance (g⁴) under the model ``theta`` plus the systematic floor.

        The noise terms give the exact covariance; a rate ramp (deterministic, no variance of
        its own) is given the *relative* scatter of the noise at each τ, so that adding R to
        a model can never make the points look more precise (which would favour R)."""
        c = theta @ self.kernel_c
        cov = np.einsum("p,q,pqij->ij", c, c, self.basis)
        stoch = np.any(self.kernel_c != 0, axis=1)
        mu = self.mu(theta)
        mu_s = np.maximum(self.g[:, stoch] @ theta[stoch], 1e-12 * mu)
        ratio = mu / mu_s
        return cov * np.outer(ratio, ratio) + np.diag((floor * mu) ** 2)


def _fit_gamma(
    p: FitProblem,
    active: np.ndarray,
    nu: np.ndarray | None,
    floor: float,
    bounded: bool = True,
    weights: np.ndarray | None = None,
    iterations: int = 50,
) -> tuple[np.ndarray, np.ndarray]:
    """Maximum-likelihood θ (``active`` terms only, θ ≥ 0 and, when ``bounded``, ≤ the
    envelope) by Fisher scoring (:func:`benchctl.analysis.allan.gamma.gamma_irls`) for
    AVAR_i ~ μ_i·χ²_ν/ν, μ = Σ_j θ_j g_j(τ). ``nu`` fixed, or ``None``: ν_i from the model's
    own covariance plus floor (updated each step); ``weights`` (0…1, robust stage) multiply ν.
    Returns (θ, ν_eff) (unweighted ν)."""
    upper = p.upper() if bounded else np.full(len(p.names), np.inf)

    def nu_of(theta: np.ndarray) -> np.ndarray:
        return nu if nu is not None else _nu_eff(p, theta, floor)

    theta = gamma_irls(p.d, p.g, nu_of, active=active, upper=upper, weights=weights,
                       iterations=iterations)
    return theta, nu_of(theta)


def _nu_eff(p: FitProblem, theta: np.ndarray, floor: float) -> np.ndarray:
    """EDF of each point under the model, with the systematic floor: 1/(1/ν + f²/2)."""
    mu = p.mu(theta)
    var = np.diag(p.cov(theta, 0.0))
    nu = np.where(var > 0, 2.0 * mu**2 / np.maximum(var, 1e-300), 1e12)
    return 1.0 / (1.0 / np.maximum(nu, 1.0) + floor**2 / 2.0)


def chi2_per_dof_of(p: FitProblem, theta: np.ndarray, floor: float, n_free: int) -> float:
    """Generalised χ²/dof: rᵀ Σ⁻¹ r / (points - free terms), Σ the model covariance + floor."""
    r = p.d - p.mu(theta)
    cov = p.cov(theta, floor)
    sol = np.linalg.lstsq(cov, r, rcond=None)[0]
    return float(r @ sol) / max(1, p.d.size - n_free)


def _robust_var(p: FitProblem, theta: np.ndarray, nu: np.ndarray, floor: float,
                active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(naive, sandwich) variances of the scaled θ of ``active`` terms: the gamma fit treats
    the points as independent, the sandwich uses the full model covariance (neighbouring τ of
    the overlapping AVAR are correlated, ≈ 0.5 white FM … 0.9 random-walk FM per octave)."""
    gs = p.g[:, active]
    mu = p.mu(theta)
    w = nu / (2.0 * mu**2)
    info = gs.T @ (w[:, None] * gs)
    inv = np.linalg.pinv(info)
    meat = gs.T @ (w[:, None] * p.cov(theta, floor) * w[None, :]) @ gs
    sand = inv @ meat @ inv
    return np.diag(inv), np.diag(sand)


# coefficient (SI, squared) → kernel amplitude in sample units: c' = c·τ0^e (allan.KERNELS)
_KERNEL_OF_TERM: dict[str, tuple[str, int] | None] = {
    "Q": ("Q", -2), "N": ("N", -1), "B": ("B", 0), "K": ("K", 1), "R": None,
}


def make_problem(allan: AllanResult, sel: np.ndarray, names: list[str]) -> FitProblem:
    tau = allan.tau_s[sel]
    d = allan.avar_g2[sel]
    raw = np.column_stack([term_basis(t, tau) for t in names])
    scale = np.min(d[:, None] / raw, axis=0)  # a term alone reaching the data: θ ≈ 1
    tau0 = 1.0 / allan.fs_hz
    kc = np.zeros((len(names), len(KERNELS)))
    for j, name in enumerate(names):
        spec = _KERNEL_OF_TERM[name]
        if spec is not None:  # a rate ramp is deterministic: no variance of its own
            kc[j, KERNELS.index(spec[0])] = scale[j] * tau0 ** spec[1]
    basis = avar_cov_basis(tuple(int(m) for m in allan.m[sel]), int(allan.n_samples))
    return FitProblem(names, tau, d, np.maximum(allan.edf[sel], 1.0), raw * scale, scale, kc,
                    basis)


def _paule_mandel(p: FitProblem, active: np.ndarray, floor0: float) -> tuple[float, np.ndarray]:
    """Smallest floor f ≥ ``floor0`` with Pearson Σ (d-μ)²ν_eff/(2μ²) ≤ dof (unbounded
    refits)."""
    dof = max(1, p.d.size - int(active.sum()))

    def pearson(f: float) -> tuple[float, np.ndarray]:
        th, nu = _fit_gamma(p, active, None, f, bounded=False)
        mu = p.mu(th)
        return float(np.sum(nu * (p.d - mu) ** 2 / (2 * mu**2))) / dof, th

    x, th = pearson(floor0)
    if x <= 1.0:
        return floor0, th
    lo, hi = math.log(floor0), math.log(4.0)
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        x, th = pearson(math.exp(mid))
        lo, hi = (mid, hi) if x > 1.0 else (lo, mid)
    f = math.exp(hi)
    return f, _fit_gamma(p, active, None, f, bounded=False)[0]


def _lr_stats(p: FitProblem, active: np.ndarray, floor: float
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Full fit of ``active`` terms and, per active term, the adjusted likelihood-ratio
    statistic Λ_j·var_naive/var_robust (Λ_j = 2(ℓ_full - ℓ_without j), same ν) —
    Rotnitzky–Jewell correction for the correlation the independent-gamma likelihood ignores.
    Returns (θ, ν, Λ*, robust sd of θ)."""
    theta, nu = _fit_gamma(p, active, None, floor)
    ll = gamma_loglik(p.d, p.mu(theta), nu)
    naive, robust = _robust_var(p, theta, nu, floor, active)
    lam = np.zeros(len(p.names))
    sd = np.zeros(len(p.names))
    sd[active] = np.sqrt(np.maximum(robust, 0.0))
    for k, j in enumerate(np.flatnonzero(active)):
        if theta[j] <= 0:
            continue
        without = active.copy()
        without[j] = False
        th0, _ = _fit_gamma(p, without, nu, floor)
        lr = max(0.0, 2.0 * (ll - gamma_loglik(p.d, p.mu(th0), nu)))
        lam[j] = min(LR_CLIP, lr * min(1.0, naive[k] / robust[k]) if robust[k] > 0 else lr)
    return theta, nu, lam, sd


def _gross(p: FitProblem, j: int, theta_j: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mask of the fit range's points below term ``j`` alone's 0.1 % quantile, r, ν) at
    scaled coefficient ``theta_j`` (see :func:`_contradiction`)."""
    d, edf, g = p.env if p.env is not None else (p.d, p.edf, p.g)
    f = min(p.floor, CONTRADICTION_FLOOR)
    nu = 1.0 / (1.0 / edf + f * f / 2.0)
    r = d / np.maximum(theta_j * g[:, j], 1e-300)
    return r < chdtri(nu, 1.0 - CONTRADICTION_POINT) / nu, r, nu


def _contradiction(p: FitProblem, j: int, theta_j: float) -> float:
    """Joint evidence that term ``j`` alone (scaled coefficient ``theta_j``) sits above the data:
    Σ_i ν_i (r_i - 1 - ln r_i) over the points of the fit range (excluded ones included) where
    the data lie below the term alone's 0.1 % quantile, r_i = AVAR_i / term_j(τ_i) <
    χ²_ν(0.001)/ν (0 unless there are two or more) — the likelihood-ratio statistic of "true
    AVAR ≥ the term" at those τ
    (statistical residuals of a dominant term do not count; they are the fit's χ²). ν_i: the
    point's EDF with the fit's floor, at most :data:`CONTRADICTION_FLOOR` (excess power
    elsewhere must not hide points that lie far below a term)."""
    gross, r, nu = _gross(p, j, theta_j)
    if np.count_nonzero(gross) < 2:  # one extreme point alone is a fluctuation, not a verdict
        return 0.0
    return float(np.sum(np.where(gross, nu * (r - 1.0 - np.log(r)), 0.0)))


def contradicting_tau(p: FitProblem, j: int, theta_j: float) -> np.ndarray:
    """τ (s) of the points that contradict term ``j`` at scaled coefficient ``theta_j``."""
    tau = p.env_tau if p.env_tau is not None else p.tau
    return tau[_gross(p, j, theta_j)[0]]


def _contradiction_limit(p: FitProblem) -> float:
    """χ²₀.₉₉ on the number of points: conservative for the chi-bar-square of the test."""
    n = p.env[0].size if p.env is not None else p.d.size
    return float(chdtri(n, 1.0 - CONTRADICTION_RISK))


def _largest_uncontradicted(p: FitProblem, j: int, theta_j: float) -> float:
    """Largest θ_j ≤ ``theta_j`` whose term is not contradicted (bisection)."""
    lo, hi = 0.0, theta_j
    limit = _contradiction_limit(p)
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _contradiction(p, j, mid) <= limit else (lo, mid)
    return lo


Contradicted = dict[int, tuple[float, np.ndarray, bool]]
"""Per contradicted term index: (scaled coefficient when it was found contradicted, τ in s
of the points that contradicted it, True when it was the last term and was kept reduced)."""


def backward_eliminate(
    p: FitProblem, floor: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[int, tuple[float, float, float]],
           Contradicted]:
    """Backward elimination: drop the term furthest below its :data:`SUPPORT_THRESHOLD` and
    refit, until every remaining term passes; then a passing term that the data contradict
    (:func:`_contradiction` above the 1 % limit) is dropped too, with the largest
    uncontradicted value as its bound, and the rest refitted (a contradicted last term is kept
    at its largest uncontradicted value). Returns the final (θ, Λ*, 1σ of θ), per dropped
    term index (θ, 1σ, Λ*) defining its upper bound θ + 2σ, and the contradicted terms."""
    active = np.ones(len(p.names), dtype=bool)
    dropped: dict[int, tuple[float, float, float]] = {}
    contradicted: Contradicted = {}
    limit = _contradiction_limit(p)
    while True:
        theta, _nu, lam, sd = _lr_stats(p, active, floor)
        idx = np.flatnonzero(active)
        if idx.size == 0:
            return theta, lam, sd, dropped, contradicted
        margin = np.array([lam[j] / SUPPORT_THRESHOLD[p.names[j]] for j in idx])
        j = int(idx[np.argmin(margin)])
        if margin.min() < 1.0:
            dropped[j] = (float(theta[j]), float(sd[j]), float(lam[j]))
            active[j] = False
            continue
        contra = np.array([_contradiction(p, int(k), float(theta[k])) for k in idx])
        if contra.max() <= limit:
            return theta, lam, sd, dropped, contradicted
        j = int(idx[np.argmax(contra)])
        contradicted[j] = (float(theta[j]), contradicting_tau(p, j, float(theta[j])),
                           bool(idx.size == 1))
        if idx.size == 1:  # the last term stays, reduced to its largest uncontradicted value
            theta[j] = _largest_uncontradicted(p, j, float(theta[j]))
            sd[j] = min(sd[j], theta[j])
            return theta, lam, sd, dropped, contradicted
        dropped[j] = (_largest_uncontradicted(p, j, float(theta[j])), 0.0, float(lam[j]))
        active[j] = False


def _biweight_fit(p: FitProblem, active: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """Robust (one-sided Tukey biweight, c = 4.685) version of the unbounded fit: iteratively,
    the floor is set so that median(z²) = 0.455 (the χ²₁ median; at least
    :data:`SYSTEMATIC_FLOOR`) and points *above* the model are down-weighted by (1 - (z/c)²)²
    — lines and combs add power, they never remove it, so a point below the model is evidence
    against it and keeps its weight. Returns (θ, floor, deviance residuals z)."""
    w = np.ones(p.d.size)
    floor = SYSTEMATIC_FLOOR
    theta = np.zeros(len(p.names))
    z = np.zeros(p.d.size)
    for _ in range(12):
        theta, _ = _fit_gamma(p, active, None, floor, bounded=False, weights=w)
        nu_stat = _nu_eff(p, theta, 0.0)
        r = p.d / p.mu(theta)
        dev = np.maximum(r - 1.0 - np.log(r), 0.0)

        def med(f: float, nu_stat: np.ndarray = nu_stat, dev: np.ndarray = dev) -> float:
            return float(np.median(dev / (1.0 / nu_stat + f * f / 2.0)))

        new = SYSTEMATIC_FLOOR
        if med(new) > 0.455:
            lo, hi = math.log(new), math.log(4.0)
            for _b in range(40):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if med(math.exp(mid)) > 0.455 else (lo, mid)
            new = math.exp(hi)
        z = np.sign(r - 1.0) * np.sqrt(dev / (1.0 / nu_stat + new * new / 2.0))
        w_new = np.where(z <= 0, 1.0, np.where(z < 4.685, (1.0 - (z / 4.685) ** 2) ** 2, 0.0))
        if np.count_nonzero(w_new) < int(active.sum()) + 2:
            break
        done = abs(new - floor) <= 1e-4 * floor and np.allclose(w_new, w, atol=1e-4)
        floor, w = new, w_new
        if done:
            break
    return theta, floor, z


def adequacy(p: FitProblem) -> tuple[FitProblem, np.ndarray, float]:
    """Goodness of fit with the stated floor (unbounded fit: the envelope must not hide a point
    that the model cannot describe); when it fails (χ²/dof > :data:`GOF_THRESHOLD`), the
    robust fit (:func:`_biweight_fit`) marks points with z > :data:`OUTLIER_Z` above the model
    (at most a third, largest first) as not described by it; they are excluded and the floor is
    raised until the Pearson χ²/dof of the kept points is 1 (Paule–Mandel). Returns (problem
    on kept points, keep mask, floor)."""
    keep = np.ones(p.d.size, dtype=bool)
    active = np.ones(len(p.names), dtype=bool)
    theta, _ = _fit_gamma(p, active, None, SYSTEMATIC_FLOOR, bounded=False)
    if chi2_per_dof_of(p, theta, SYSTEMATIC_FLOOR, len(p.names)) <= GOF_THRESHOLD:
        return p, keep, SYSTEMATIC_FLOOR
    _, _, z = _biweight_fit(p, active)
    worst = np.argsort(-z)[: p.d.size // 3]
    keep[worst[z[worst] > OUTLIER_Z]] = False
    cur = p.subset(keep)
    floor, _ = _paule_mandel(cur, active, SYSTEMATIC_FLOOR)
    return cur, keep, floor
