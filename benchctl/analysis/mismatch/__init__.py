"""benchctl.analysis.mismatch — how the read/update mismatch biases the noise coefficients.

The MCU reads at f_r, the sensor updates at f_u: the record is the update sequence held (f_r > f_u)
or decimated (f_r < f_u). Pure functions (docs/analysis/mismatch.md):

* :func:`mismatch_law` — expected as-sampled k′ and k′/k for Q, N, B, K, R (over the fit's τ
  points, :func:`fit_taus`) and for the band density, from f_r/f_u, the read mode and the torn
  fraction; :func:`regime_of` names the regime (hold, near-synchronous, skip);
  :func:`update_autocorrelation` measures a sensor's own update correlation (filters narrower
  than ODR/2 alias less).
* :func:`refer_to_sensor` — as-sampled estimates (:class:`Estimate`) → referred-to-sensor
  values with intervals, the factor used and its uncertainty, and notes.
* building blocks: :func:`frame_avar` / :func:`frame_avar_terms` (exact expected AVAR of the
  frame record), :func:`sensor_avar`, :func:`frame_psd`, :func:`density_ratio`,
  :func:`white_long_tau_ratio`, :func:`expected_fit`, :class:`SensorNoise`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from benchctl.analysis._lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(__name__, {
    "SensorNoise": ".variogram",
    "frame_avar": ".variogram",
    "frame_avar_terms": ".variogram",
    "sensor_avar": ".variogram",
    "frame_psd": ".density",
    "density_ratio": ".density",
    "white_long_tau_ratio": ".density",
    "expected_fit": ".response",
    "MismatchLaw": ".law",
    "mismatch_law": ".law",
    "fit_taus": ".law",
    "regime_of": ".law",
    "update_autocorrelation": ".law",
    "Estimate": ".refer",
    "Referred": ".refer",
    "ReferredEstimates": ".refer",
    "refer_to_sensor": ".refer",
})

if TYPE_CHECKING:  # static checkers and IDEs see the eager imports
    from benchctl.analysis.mismatch.density import density_ratio, frame_psd, white_long_tau_ratio
    from benchctl.analysis.mismatch.law import (
        MismatchLaw,
        fit_taus,
        mismatch_law,
        regime_of,
        update_autocorrelation,
    )
    from benchctl.analysis.mismatch.refer import (
        Estimate,
        Referred,
        ReferredEstimates,
        refer_to_sensor,
    )
    from benchctl.analysis.mismatch.response import expected_fit
    from benchctl.analysis.mismatch.variogram import (
        SensorNoise,
        frame_avar,
        frame_avar_terms,
        sensor_avar,
    )

__all__ = [
    "Estimate",
    "MismatchLaw",
    "Referred",
    "ReferredEstimates",
    "SensorNoise",
    "density_ratio",
    "expected_fit",
    "fit_taus",
    "frame_avar",
    "frame_avar_terms",
    "frame_psd",
    "mismatch_law",
    "refer_to_sensor",
    "regime_of",
    "sensor_avar",
    "update_autocorrelation",
    "white_long_tau_ratio",
]
