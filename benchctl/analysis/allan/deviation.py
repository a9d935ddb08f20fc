"""Overlapping Allan variance of acceleration samples, τ grids, EDF and confidence intervals.

Definitions (NIST SP 1065 eq. 11, IEEE Std 952): for samples ``y_k`` in g at rate ``fs`` (Hz),
phase ``x_k = Σ_{j<k} (y_j - ȳ) / fs`` (x_0 = 0, N+1 points), ``τ = m / fs`` and

    AVAR(τ) = Σ_{i=0}^{N-2m} (x_{i+2m} - 2x_{i+m} + x_i)² / (2 τ² (N + 1 - 2m))      [g²]

(overlapping estimator, every start index). ADEV = √AVAR [g]. This is exactly
``allantools.oadev(y, rate=fs, data_type="freq", taus=m/fs)``.

Confidence intervals: the AVAR points are decomposed into a mixture of white PM (Q), white
FM (N), flicker FM (B), random-walk FM (K) and a rate ramp (R) by maximum likelihood
(:mod:`benchctl.analysis.allan.mixture`); at every τ the EDF and the skewness of the estimator
are those of that mixture (exact sums for the sampled process, :mod:`benchctl.analysis.allan.
edf`), the interval a three-moment shifted chi-square, and α the type carrying most of the
noise AVAR there. A single noise type identified per τ (the lag-1 method,
:mod:`benchctl.analysis.allan.noise_id`) is not used: it is fooled by mixtures (white + random
walk records read as flicker where white carries ≥ 97 % of the AVAR). Simultaneous bands,
chi-square limits and the interval of the ADEV minimum: :mod:`benchctl.analysis.allan.limits`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from scipy.special import chdtri

from benchctl.analysis._base import DEFAULT_CHUNK, Result, SampleSource
from benchctl.analysis.allan.core import oadev_from_phase, phase_from_samples, tau_grid
from benchctl.analysis.allan.edf import estimator_quantiles, nu_eff
from benchctl.analysis.allan.limits import AdevMinimum, adev_minimum, avar_limits, sidak_risk
from benchctl.analysis.allan.mixture import (
    SYSTEMATIC_FLOOR,
    fit_composition,
    mixture_statistics,
    to_ieee,
)

TauGridKind = Literal["octave", "decade", "dense"]
DESCRIBED_RISK = 0.01
"""Simultaneous risk of the check that the mixture describes every AVAR point."""


@dataclass(frozen=True)
class AllanResult(Result):
    """Overlapping Allan variance of one record.

    ``tau_s`` s; ``avar_g2`` g²; ``adev_g`` g; ``ci_low_g``/``ci_high_g`` ADEV bounds in g at
    ``confidence`` (two-sided); ``edf`` equivalent degrees of freedom of each AVAR estimate
    under the noise mixture ``composition`` (IEEE 952 squared coefficients: Q² g²s²,
    N² g²/Hz, B² g², K² g²/s, R² g²/s²; fitted to the points with τ ≥
    ``composition_tau_min_s``); ``mixture_avar_g2`` that mixture's AVAR (g²) at each τ;
    ``alpha`` the power-law exponent of the type carrying most of its noise AVAR there
    (0 white FM, -1 flicker FM, -2 random-walk FM, +2 white PM); ``n_terms`` second
    differences averaged; ``warnings`` one sentence each where the intervals rest on the
    mixture outside what it describes; ``minimum`` the ADEV minimum with its interval
    (:func:`benchctl.analysis.allan.limits.adev_minimum`; None without a usable point).
    """

    fs_hz: float
    n_samples: int
    m: np.ndarray
    tau_s: np.ndarray
    avar_g2: np.ndarray
    adev_g: np.ndarray
    n_terms: np.ndarray
    alpha: np.ndarray
    edf: np.ndarray
    ci_low_g: np.ndarray
    ci_high_g: np.ndarray
    confidence: float
    grid: str
    composition: dict[str, float] = field(default_factory=dict)
    mixture_avar_g2: np.ndarray = field(default_factory=lambda: np.zeros(0))
    composition_tau_min_s: float | None = None
    warnings: tuple[str, ...] = ()
    minimum: AdevMinimum | None = None

    def band_g(
        self,
        confidence: float,
        *,
        floor: float = 0.0,
        where: np.ndarray | None = None,
        upper_only: bool = False,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Simultaneous ADEV band (low, high in g) over the τ points ``where`` (default all):
        each point's interval at the Šidák level ``confidence``^(1/points), two-sided or,
        with ``upper_only``, one-sided upper (low = 0); see :func:`avar_limits`. Points
        outside ``where`` get NaN."""
        sel = np.ones(self.tau_s.size, dtype=bool) if where is None else np.asarray(where)
        lo = np.full(self.tau_s.size, np.nan)
        hi = np.full(self.tau_s.size, np.nan)
        n = int(sel.sum())
        if n == 0:
            return lo, hi
        lo_av, hi_av = avar_limits(self.avar_g2[sel], self.edf[sel],
                                   sidak_risk(1.0 - confidence, n), floor, upper_only)
        lo[sel], hi[sel] = np.sqrt(lo_av), np.sqrt(hi_av)
        return lo, hi


def _described(avar: np.ndarray, mean: np.ndarray, edf: np.ndarray,
               use: np.ndarray) -> np.ndarray:
    """False at the points of ``use`` whose AVAR lies outside the mixture's simultaneous
    1 - :data:`DESCRIBED_RISK` range (chi-square on the EDF with the stated systematic
    floor), True elsewhere."""
    n = max(1, int(use.sum()))
    nu = nu_eff(edf, SYSTEMATIC_FLOOR)
    risk = 1.0 - (1.0 - DESCRIBED_RISK) ** (1.0 / n)
    q_lo = chdtri(nu, 1.0 - risk / 2.0) / nu
    q_hi = chdtri(nu, risk / 2.0) / nu
    return ~use | ((avar >= mean * q_lo) & (avar <= mean * q_hi))


#: fewest Allan points above ``composition_tau_min_s`` the mixture is fitted to; with fewer it
#: is fitted to every τ and a warning says so
MIN_COMPOSITION_POINTS = 3

def _warnings(tau: np.ndarray, avar: np.ndarray, mean: np.ndarray, described: np.ndarray,
              below: np.ndarray) -> tuple[str, ...]:
    out: list[str] = []
    if (~described).any():
        pts = ", ".join(f"{t:g} s ({np.sqrt(a / m):.2f})" for t, a, m in
                        zip(tau[~described], avar[~described], mean[~described], strict=True))
        out.append("the noise mixture behind the Allan intervals does not describe the AVAR at "
                   f"tau = {pts} (data/mixture ADEV); the intervals there assume its EDF")
    if below.any() and (~below).any():
        out.append(f"tau < {tau[~below].min():g} s was left out of the noise mixture behind the "
                   "Allan intervals; the intervals there assume the mixture extrapolated")
    return tuple(out)


def allan(
    source: SampleSource,
    fs_hz: float,
    *,
    scale: float = 1.0,
    ms: np.ndarray | None = None,
    grid: TauGridKind = "octave",
    per_decade: int = 10,
    cap_fraction: float = 0.25,
    confidence: float = 0.683,
    backend: str = "auto",
    chunk: int = DEFAULT_CHUNK,
    allow_pm: bool = True,
    composition_tau_min_s: float | None = None,
) -> AllanResult:
    """Overlapping AVAR of ``source`` (units × ``scale`` = g) sampled at ``fs_hz``.

    ``ms``: explicit averaging factors (else :func:`tau_grid` with ``grid``/``per_decade``/
    ``cap_fraction``). Confidence intervals from the noise mixture fitted to the AVAR points
    with τ ≥ ``composition_tau_min_s`` (s; default all; e.g. above held samples); see the
    module docstring. ``allow_pm=False`` leaves white PM (Q) out of the mixture.
    """
    n = len(source)
    if ms is None:
        ms = tau_grid(n, grid, per_decade, cap_fraction)
        grid_name: str = grid
    else:
        ms = np.asarray(ms, dtype=np.int64)
        ms = ms[(ms >= 1) & (ms <= (n - 1) // 2)]
        grid_name = "explicit"
    x = phase_from_samples(source, fs_hz, scale, chunk, backend)
    avar = oadev_from_phase(x, fs_hz, ms, backend)
    del x
    tau = ms / fs_hz
    use = np.ones(ms.size, dtype=bool)
    short: str | None = None
    if composition_tau_min_s is not None:
        use = tau >= composition_tau_min_s * (1 - 1e-12)
        if use.sum() < MIN_COMPOSITION_POINTS:  # a record too short above the cut
            short = (f"the record has {int(use.sum())} Allan points at tau >= "
                     f"{composition_tau_min_s:g} s, too few for the noise mixture behind the "
                     "Allan intervals: it was fitted to every tau (held samples included), so "
                     "the intervals may be too wide or too narrow")
            use = np.ones(ms.size, dtype=bool)
    coef = fit_composition(avar, ms, n, allow_pm=allow_pm, use=use)
    mean, edf, skew, alpha = mixture_statistics(coef, ms, n)
    tail = (1.0 - confidence) / 2.0
    q_lo, q_hi = estimator_quantiles(edf, skew, tail, 1.0 - tail)
    described = _described(avar, mean, edf, use & np.isfinite(avar) & (avar > 0))
    ci_low = np.sqrt(avar / q_hi)
    return AllanResult(
        fs_hz=float(fs_hz),
        n_samples=n,
        m=ms,
        tau_s=tau,
        avar_g2=avar,
        adev_g=np.sqrt(avar),
        n_terms=n + 1 - 2 * ms,
        alpha=alpha,
        edf=edf,
        ci_low_g=ci_low,
        ci_high_g=np.sqrt(avar / q_lo),
        confidence=confidence,
        grid=grid_name,
        composition=to_ieee(coef, fs_hz),
        mixture_avar_g2=mean,
        composition_tau_min_s=composition_tau_min_s,
        warnings=((short,) if short else ()) + (
            _warnings(tau, avar, mean, described, ~use) if ms.size else ()),
        minimum=adev_minimum(tau, avar, ci_low, edf, confidence, where=use),
    )
