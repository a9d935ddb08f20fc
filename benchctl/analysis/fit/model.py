"""The IEEE Std 952 noise model (terms, units, basis functions), its calibrated constants and
the result types of the fit (see :mod:`benchctl.analysis.fit.ieee952`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from benchctl.analysis._base import Result
from benchctl.analysis.allan.deviation import AllanResult
from benchctl.analysis.allan.mixture import SYSTEMATIC_FLOOR

TERMS: tuple[str, ...] = ("Q", "N", "B", "K", "R")
UNITS: dict[str, str] = {"Q": "g·s", "N": "g/√Hz", "B": "g", "K": "g/√s", "R": "g/s"}
_FLICKER = 2.0 * math.log(2.0) / math.pi

SUPPORT_THRESHOLD: dict[str, float] = {"Q": 4.0, "N": 4.0, "B": 4.0, "K": 4.0, "R": 4.0}
"""Adjusted likelihood-ratio statistic Λ* a term needs to be *supported* (per term; all 4.0,
≈ 2.3 % for the nominal ½χ²₀ + ½χ²₁). Calibration by simulation (300 records each of white and
white + random walk, 3 h and 12 h at 1 Hz, seeds 1000·h + 0…299 / + 500…799): the largest
97.5 % quantile of Λ* over the four cases is 3.0 (Q), 4.0 (B), 0.9 (K), 3.5 (R)."""
GOF_THRESHOLD = 3.0
"""χ²/dof (full covariance, stated floor) above which the power-law model is declared not to
describe the data."""
ENVELOPE_RISK = 0.01
"""Simultaneous risk of the envelope: no term alone may exceed any point's upper limit at the
one-sided level 0.99^(1/points) (Šidák), so a supported term never sits significantly above
the data (the 68 % limit itself is exceeded by a correct model at ~16 % of points)."""
LR_CLIP = 1e9
"""Λ* is reported at most this large (removing a dominant term changes ℓ by ~10³⁰⁰)."""
CONTRADICTION_RISK = 0.01
CONTRADICTION_POINT = 0.001
CONTRADICTION_FLOOR = 0.25
"""A supported term must not be contradicted by the points that lie below its 0.1 % quantile
(at least two such points): the likelihood-ratio statistic of "true AVAR ≥ the term alone"
there must stay under χ²₀.₉₉(points), with the points' EDF and the fit's floor capped at 25 %
in AVAR."""
OUTLIER_Z = 3.5
"""|deviance residual| (with the estimated floor) beyond which a τ point is excluded as not
described by the model (lines, combs), one at a time, at most a third of the points."""


def term_basis(name: str, tau: np.ndarray) -> np.ndarray:
    return {
        "Q": 3.0 / tau**2,
        "N": 1.0 / tau,
        "B": np.full_like(tau, _FLICKER),
        "K": tau / 3.0,
        "R": tau**2 / 2.0,
    }[name]


@dataclass(frozen=True)
class NoiseTerm(Result):
    """One IEEE 952 coefficient in ``unit``: ``value`` (None when only bounded), 1σ interval
    ``low``…``high``, or ``upper_bound`` when the data cannot support the term;
    ``lr_statistic`` the adjusted likelihood-ratio statistic of the term (None: not fitted)."""

    name: str
    unit: str
    supported: bool
    value: float | None
    low: float | None
    high: float | None
    upper_bound: float | None
    lr_statistic: float | None = None


@dataclass(frozen=True)
class Ieee952Fit(Result):
    """IEEE Std 952 fit: ``terms`` by name; ``tau_min_s``/``tau_max_s`` range used;
    ``white_density_one_sided_ug_rthz`` = √2·N in µg/√Hz (comparable to the PSD's ASD).

    ``chi2_per_dof``: goodness of fit (full AVAR covariance, stated floor only) of the final
    model on the points used, with ``dof`` = points used - fitted (non-zero) terms (≥ 1);
    ``model_adequate`` False when it exceeds :data:`GOF_THRESHOLD` or points had to be
    excluded; ``systematic_floor`` the relative AVAR
    error actually added (≥ :data:`SYSTEMATIC_FLOOR`, raised to make χ²/dof = 1 when the
    model is inadequate); ``excluded_tau_s`` τ points (s) left out as not described by the
    power-law model; ``warnings`` human-readable text for the report."""

    terms: dict[str, NoiseTerm]
    tau_min_s: float
    tau_max_s: float
    n_points: int
    chi2_per_dof: float
    white_density_one_sided_ug_rthz: float | None
    model_adequate: bool = True
    systematic_floor: float = SYSTEMATIC_FLOOR
    excluded_tau_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    warnings: tuple[str, ...] = ()
    dof: int | None = None

    def model_avar_g2(self, tau_s: np.ndarray) -> np.ndarray:
        """Fitted AVAR (g²) at ``tau_s`` (supported terms only)."""
        tau = np.asarray(tau_s, dtype=float)
        out = np.zeros_like(tau)
        for name, t in self.terms.items():
            if t.supported and t.value is not None:
                out += t.value**2 * term_basis(name, tau)
        return out


def select_tau(allan: AllanResult, tau_min_s: float | None, tau_max_s: float | None) -> np.ndarray:
    sel = np.isfinite(allan.avar_g2) & (allan.avar_g2 > 0)
    if tau_min_s is not None:
        sel &= allan.tau_s >= tau_min_s * (1 - 1e-12)
    if tau_max_s is not None:
        sel &= allan.tau_s <= tau_max_s * (1 + 1e-12)
    return sel
