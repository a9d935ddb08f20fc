"""A run's referral (``RunAnalysis.referral``) as named metrics with uncertainties and caveats.

Metric names of :mod:`benchctl.report.metrics` (``noise_density_sensor``,
``velocity_random_walk_sensor``, ``acceleration_random_walk_sensor``, ``mismatch_factor_*``,
``mismatch_ratio``, ``mismatch_regime``), µg-based units. Every referral note becomes a run note
that qualifies these metrics (a caveat shown at the numbers). Withheld or not referable values
are None (their note says why); the factor of the law is given whenever the referral has one.
"""

from __future__ import annotations

from typing import Any

from benchctl.report.compute import uncertainty as unc
from benchctl.report.model import Uncertainty

UG = 1e6  # g -> µg
#: referral name -> (referred metric, factor metric, scale of its values to the metric's unit)
REFERRED: dict[str, tuple[str, str, float]] = {
    "density": ("noise_density_sensor", "mismatch_factor_noise_density", 1.0),
    "N": ("velocity_random_walk_sensor", "mismatch_factor_velocity_random_walk", UG),
    "K": ("acceleration_random_walk_sensor", "mismatch_factor_acceleration_random_walk", UG),
}
REGIME_CODE = {"skip": -1, "near-synchronous": 0, "hold": 1}
METRICS: tuple[str, ...] = ("mismatch_ratio", "mismatch_regime",
                            *(m for pair in REFERRED.values() for m in pair[:2]))
#: how the report names the referral in a run's notes
PREFIX = "referred to the sensor: "


def _put(out: Any, name: str, value: float | int | None, u: Uncertainty | None) -> None:
    out.put(name, value, u if value is not None else None)


def referral_metrics(referral: Any, out: Any) -> None:
    """Put the metrics of ``referral`` (a :class:`benchctl.analysis.mismatch.run.RunReferral`,
    None: nothing) into ``out`` (an :class:`~benchctl.report.compute.outcome.Outcome`)."""
    if referral is None:
        return
    ref = referral.referred
    ratio = ref.ratio
    ratio_se = (ratio * ref.update_rate_stderr_hz / ref.update_rate_hz
                if ratio is not None and ref.update_rate_stderr_hz is not None
                and ref.update_rate_hz else None)
    _put(out, "mismatch_ratio", ratio, unc.stderr(ratio_se))
    _put(out, "mismatch_regime", None if ref.regime is None else REGIME_CODE[ref.regime], None)
    for key, (metric, factor_metric, scale) in REFERRED.items():
        r = ref.values.get(key)
        if r is None:
            _put(out, metric, None, None)
            _put(out, factor_metric, None, None)
            continue
        shown = r.value is not None and referral.valid
        lo = None if r.low is None else r.low * scale
        hi = None if r.high is None else r.high * scale
        _put(out, metric, r.value * scale if shown and r.value is not None else None,
             unc.interval(lo, hi, 0.683))
        _put(out, factor_metric, r.factor, unc.stderr(r.factor_stderr))
    for text in referral.notes:
        out.note(PREFIX + text, METRICS)
