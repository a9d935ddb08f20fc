"""Kalibr ``imu.yaml`` from the IEEE 952 fit of a record (accelerometer part).

Mapping (Kalibr's IMU noise model, continuous time, SI units; g = 9.80665 m/s²):

=================================  ====================================  ===================
Kalibr key                         from                                  unit
=================================  ====================================  ===================
``accelerometer_noise_density``    N, velocity random walk: σ(1 s) = N   m/s²/√Hz = m/s^1.5
``accelerometer_random_walk``      K, acceleration random walk: σ(3 s)   m/s³/√Hz = m/s^2.5
                                   = K  (AVAR term K²τ/3)
``update_rate``                    the record's sample rate              Hz
=================================  ====================================  ===================

Kalibr's white-noise density is the *continuous-time* density σ_a of its model, which is the
IEEE 952 N (AVAR N²/τ) — not the one-sided ASD of the PSD (√2·N). Its random walk σ_ba is the
IEEE 952 K. A term the fit does not support is written as its upper bound with a comment
saying so; a fit whose model does not describe the data (``model_adequate`` False) gets a
warning comment at the top; without any value :class:`ValueError` says why. The gyroscope
keys Kalibr also needs are not written (commented): this bench measures an accelerometer only.
"""

from __future__ import annotations

from typing import Any

G = 9.80665  # m/s² per g


def kalibr_yaml(fit: Any, rate_hz: float, *, topic: str = "/imu0") -> str:
    """imu.yaml text for an :class:`benchctl.analysis.fit.ieee952.Ieee952Fit` (terms in g units)."""
    lines = ["# accelerometer noise from benchctl's IEEE 952 fit (see docs/report.md)"]
    if getattr(fit, "model_adequate", True) is False:
        chi = getattr(fit, "chi2_per_dof", None)
        chi_text = "" if chi is None else f" (chi2/dof {float(chi):.3g})"
        lines.append(f"# WARNING: the power-law model does not describe the data{chi_text}: "
                     "N and K below carry")
        lines.append("# the systematic error the fit had to add; see the run's notes")

    def term(name: str, key: str) -> None:
        t = fit.terms.get(name)
        if t is None:
            raise ValueError(f"the fit has no {name} term; {key} cannot be written")
        if t.supported and t.value is not None:
            lo = "" if t.low is None else f", 1σ {t.low * G:.6g}…{t.high * G:.6g}"
            lines.append(f"{key}: {t.value * G:.6g}   # {name} = {t.value:.6g} {t.unit}{lo}")
        elif t.upper_bound is not None:
            lines.append(f"{key}: {t.upper_bound * G:.6g}   # upper bound only: {name} not "
                         "supported by the data")
        else:
            raise ValueError(f"{name} is neither fitted nor bounded; {key} cannot be written")

    term("N", "accelerometer_noise_density")
    term("K", "accelerometer_random_walk")
    lines.append("# gyroscope_noise_density / gyroscope_random_walk: not measured here (an")
    lines.append("# accelerometer bench); add your gyroscope's values before calibrating")
    lines.append(f"rostopic: {topic}")
    lines.append(f"update_rate: {rate_hz:.6g}")
    return "\n".join(lines) + "\n"
