"""Limits of the overlapping AVAR beyond the per-point 68 % intervals: chi-square limits at
any per-point risk (used for simultaneous bands and the fit's envelope) and the interval of
the Allan-deviation minimum; see :mod:`benchctl.analysis.allan.deviation`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import chdtri

from benchctl.analysis._base import Result
from benchctl.analysis.allan.edf import nu_eff


def avar_limits(
    avar: np.ndarray, edf: np.ndarray, risk: float, floor: float = 0.0,
    upper_only: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """AVAR bounds (g²) of each point at per-point ``risk`` (two-sided: risk/2 a tail;
    ``upper_only``: the upper limit at one-sided ``risk``, low = 0): chi-square on the EDF
    with the systematic ``floor`` (:func:`benchctl.analysis.allan.edf.nu_eff`).

    Chi-square, not the three-moment shape of the 68 % intervals: that shape's support starts
    above zero and understates the lower tail of the estimator beyond ≈ 1 % at EDF < 10
    (simultaneous 99 % upper limits built on it were exceeded by the true AVAR in 7–10 % of
    records; on χ² 0.3–0.9 %: docs/analysis/allan.md)."""
    nu = nu_eff(edf, floor)
    hi = avar * nu / chdtri(nu, 1.0 - (risk if upper_only else risk / 2.0))
    if upper_only:
        return np.zeros_like(avar), hi
    return avar * nu / chdtri(nu, risk / 2.0), hi


def sidak_risk(risk: float, points: int) -> float:
    """Per-point risk 1 - (1 - risk)^(1/points) that makes ``points`` independent checks
    fail together with probability ``risk`` (Šidák; conservative for positively correlated
    AVAR points)."""
    return 1.0 - (1.0 - risk) ** (1.0 / max(1, points))


@dataclass(frozen=True)
class AdevMinimum(Result):
    """Minimum of the Allan deviation over the τ grid: ``adev_g`` (g) at ``tau_s`` (s), the
    smallest measured point, and ``low_g``…``high_g`` (g) an interval for the smallest *true*
    ADEV over the grid points at ``confidence`` (at least; see :func:`adev_minimum`).
    ``at_edge`` True when the minimum is the longest τ (the ADEV is still falling: the true
    floor may lie beyond the grid) or the shortest; ``note`` one sentence then, else None."""

    adev_g: float
    tau_s: float
    low_g: float
    high_g: float
    confidence: float
    at_edge: bool
    note: str | None = None


def adev_minimum(
    tau_s: np.ndarray,
    avar_g2: np.ndarray,
    ci_low_g: np.ndarray,
    edf: np.ndarray,
    confidence: float,
    where: np.ndarray | None = None,
) -> AdevMinimum | None:
    """Interval for min_i σ_i, the smallest true ADEV over the grid points ``where`` (default
    all finite positive points), at ``confidence`` c (two-sided, each tail ≤ (1 - c)/2):

    * low = min_i ``ci_low_g``_i, the points' own lower limits (one-sided (1 - c)/2 each): it
      lies above σ_min only if the lower limit at the true minimum's τ does;
    * high = min_i hi_i with hi_i each point's one-sided upper limit (chi-square on its EDF,
      :func:`avar_limits`) at the Šidák risk of (1 - c)/2 over the points: it lies below
      σ_min only if some point's limit lies below its own σ_i.

    None when no point qualifies. Measured coverage (nominal 68.3 %): docs/analysis/allan.md.
    """
    ok = np.isfinite(avar_g2) & (avar_g2 > 0)
    if where is not None:
        ok &= np.asarray(where, dtype=bool)
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        return None
    tail = (1.0 - confidence) / 2.0
    _, hi = avar_limits(avar_g2[idx], edf[idx], sidak_risk(tail, idx.size), upper_only=True)
    k = int(idx[np.argmin(avar_g2[idx])])
    at_edge = idx.size > 1 and k in (int(idx[0]), int(idx[-1]))
    note = None
    if at_edge and k == int(idx[-1]):
        note = ("the Allan deviation is smallest at the longest tau: it is still falling, "
                "the true minimum may lie beyond the record")
    elif at_edge:
        note = "the Allan deviation is smallest at the shortest tau: it rises over the grid"
    return AdevMinimum(
        adev_g=float(np.sqrt(avar_g2[k])), tau_s=float(tau_s[k]),
        low_g=float(np.min(ci_low_g[idx])), high_g=float(np.sqrt(np.min(hi))),
        confidence=float(confidence), at_edge=bool(at_edge), note=note,
    )
