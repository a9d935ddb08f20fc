"""Overlapping Allan variance of acceleration samples, τ grids, EDF and confidence intervals.

Definitions (NIST SP 1065 eq. 11, IEEE Std 952): for samples ``y_k`` in g at rate ``fs`` (Hz),
phase ``x_k = Σ_{j<k} (y_j - ȳ) / fs`` (x_0 = 0, N+1 points), ``τ = m / fs`` and

    AVAR(τ) = Σ_{i=0}^{N-2m} (x_{i+2m} - 2x_{i+m} + x_i)² / (2 τ² (N + 1 - 2m))      [g²]

(overlapping estimator, every start index). ADEV = √AVAR [g]. This is exactly
``allantools.oadev(y, rate=fs, data_type="freq", taus=m/fs)``.

Confidence intervals: chi-square with the equivalent degrees of freedom (EDF) of the overlapping
AVAR from Greenhall's general algorithm (Greenhall & Riley 2003; NIST SP 1065 §5.2.4) for the
power-law type α at each τ. α by the lag-1 autocorrelation method (Riley & Greenhall 2004) on
the detrended non-overlapping τ-averages. Acceleration samples are *frequency* data, so α is
restricted to 0 white FM (white acceleration, N), -1 flicker FM (bias instability, B) and -2
random-walk FM (acceleration random walk, K); a PM reading (+1/+2) is accepted only when the
AVAR itself falls as τ^≤-1.5 on both sides of that τ, else it is treated as white FM (a spectral
line reads as PM to the lag-1 test but is not broadband PM noise).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from benchctl.analysis._base import DEFAULT_CHUNK, Result, SampleSource
from benchctl.analysis.allan.core import oadev_from_phase, phase_from_samples, tau_grid
from benchctl.analysis.allan.edf import avar_ci
from benchctl.analysis.allan.noise_id import noise_alpha

TauGridKind = Literal["octave", "decade", "dense"]


@dataclass(frozen=True)
class AllanResult(Result):
    """Overlapping Allan variance of one record.

    ``tau_s`` s; ``avar_g2`` g²; ``adev_g`` g; ``ci_low_g``/``ci_high_g`` ADEV bounds in g at
    ``confidence`` (two-sided); ``edf`` equivalent degrees of freedom (Greenhall); ``alpha``
    power-law exponent used for the EDF (0, -1, -2; +1/+2 only when justified, see
    :func:`noise_alpha`); ``alpha_lag1`` the unrounded lag-1 estimate (NaN: too few averages);
    ``alpha_carried`` True where α was carried over from the previous τ (fewer than 32
    non-overlapping averages); ``n_terms`` second differences averaged.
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
    alpha_lag1: np.ndarray = field(default_factory=lambda: np.zeros(0))
    alpha_carried: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))


def _alphas(
    x: np.ndarray, fs_hz: float, ms: np.ndarray, allow_pm: bool, backend: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-τ α for the EDF, the raw lag-1 estimates and the carried-over mask.

    Where too few averages exist the previous τ's α is kept (white FM before the first)."""
    alphas = np.zeros(len(ms), dtype=np.int64)
    raw = np.full(len(ms), np.nan)
    carried = np.zeros(len(ms), dtype=bool)
    last = 0
    for k, m in enumerate(ms):
        a, p = noise_alpha(x, fs_hz, int(m), allow_pm=allow_pm, backend=backend)
        if a is None:
            carried[k] = True
        else:
            last = a
            raw[k] = p
        alphas[k] = last
    return alphas, raw, carried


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
) -> AllanResult:
    """Overlapping AVAR of ``source`` (units × ``scale`` = g) sampled at ``fs_hz``.

    ``ms``: explicit averaging factors (else :func:`tau_grid` with ``grid``/``per_decade``/
    ``cap_fraction``). Confidence intervals: chi-square on EDF (see module docstring);
    ``allow_pm=False`` never uses the PM EDFs (α = +1/+2).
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
    alphas, raw, carried = _alphas(x, fs_hz, ms, allow_pm, backend)
    del x
    rows = zip(avar, alphas, ms, strict=True)
    ci = np.array([avar_ci(float(v), int(a), n, int(m), confidence) for v, a, m in rows])
    ci = ci.reshape(-1, 3)
    edf, lo, hi = ci[:, 0], ci[:, 1], ci[:, 2]
    return AllanResult(
        fs_hz=float(fs_hz),
        n_samples=n,
        m=ms,
        tau_s=ms / fs_hz,
        avar_g2=avar,
        adev_g=np.sqrt(avar),
        n_terms=n + 1 - 2 * ms,
        alpha=alphas,
        edf=edf,
        ci_low_g=np.sqrt(lo),
        ci_high_g=np.sqrt(hi),
        confidence=confidence,
        grid=grid_name,
        alpha_lag1=raw,
        alpha_carried=carried,
    )
