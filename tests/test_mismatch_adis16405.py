"""The mismatch law on a real sensor: the ADIS16405 100 Hz record (../shared/realdata) taken as
the sensor's update sequence, resampled by decimation (f_r/f_u = 0.278, 0.556: skip) and by
hold (2.224) at a read phase of 0.37 update, and fitted like the pipeline (τ ≥ 4 update periods
when oversampled). Skips only when the shared folder is absent.

* Model-free law (the record's own variogram, interpolated at lag·f_u/f_r, through the fit's
  response): the fitted N′ as predicted within 2 % (measured: ≤ 1.0 %).
* K does not move: K′/K within the fit's 1σ interval (measured: −11 … +9 % against intervals of
  ±15 … 28 %), and the parametric law says 1 within 5 %.
* The parametric law (IEEE terms, updates white up to ODR/2) over-predicts the decimated N′:
  the ADIS16405's updates are correlated (its filter is narrower than ODR/2, and a 0.56 Hz line
  sits in the record), so decimation aliases less. The referral says so in the skip regime.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from benchctl.analysis.allan.deviation import allan
from benchctl.analysis.fit.ieee952 import fit_ieee952
from benchctl.analysis.fit.model import Ieee952Fit, term_basis
from benchctl.analysis.mismatch import (
    Estimate,
    SensorNoise,
    expected_fit,
    mismatch_law,
    refer_to_sensor,
)
from benchctl.analysis.mismatch.response import point_weights
from benchctl.analysis.mismatch.variogram import empirical_variogram, frame_avar_from_variogram


def _realdata() -> Path:
    env = os.environ.get("BENCHCTL_SHARED")
    shared = Path(env) if env else Path(__file__).resolve().parents[2] / "shared"
    return shared / "realdata" / "adis16405_smac"


ADIS = _realdata()
F_U = 100.0
PHASE = 0.37

if not ADIS.is_dir():
    pytest.skip(f"real-data folder not available: {ADIS}", allow_module_level=True)


@pytest.fixture(scope="module")
def record() -> np.ndarray:
    return np.loadtxt(ADIS / "adis16405_imu1_accel_g.csv", delimiter=",", skiprows=1)


@pytest.fixture(scope="module")
def sensor(record: np.ndarray) -> dict[int, tuple[Ieee952Fit, np.ndarray]]:
    """Per axis: the fit of the 100 Hz record itself and its variogram to lag 600 000."""
    return {k: (fit_ieee952(allan(record[:, k], F_U)), empirical_variogram(record[:, k], 600_000))
            for k in range(3)}


def _used_tau(av: object, fit: Ieee952Fit) -> np.ndarray:
    tau = av.tau_s  # type: ignore[attr-defined]
    sel = ((tau >= fit.tau_min_s * (1 - 1e-12)) & (tau <= fit.tau_max_s * (1 + 1e-12))
           & ~np.isin(tau, fit.excluded_tau_s))
    return tau[sel]


@pytest.mark.slow
@pytest.mark.parametrize("axis", [0, 1, 2], ids=["x", "y", "z"])
@pytest.mark.parametrize("r", [0.278, 0.556, 2.224])
def test_resampled_adis_moves_as_predicted(record: np.ndarray, sensor: dict[int, tuple[
        Ieee952Fit, np.ndarray]], axis: int, r: float) -> None:
    fit0, gamma = sensor[axis]
    y0 = record[:, axis]
    f_r = r * F_U
    idx = np.floor(PHASE + np.arange(int(y0.size * r)) * (F_U / f_r)).astype(np.int64)
    y = y0[idx[idx < y0.size]]
    av = allan(y, f_r)
    fit = fit_ieee952(av, tau_min_s=4.0 / F_U if r >= 2 else None)
    terms = [t for t, v in fit.terms.items() if v.supported and v.value]
    assert "N" in terms and "K" in terms
    tau = _used_tau(av, fit)
    ms = np.round(tau * f_r).astype(np.int64)
    parts = {t: fit.terms[t].value ** 2 * term_basis(t, tau) for t in terms}  # type: ignore[operator]
    weights = point_weights(parts, ms, y.size, fit.systematic_floor)
    # model-free law: the fitted N′ of the resampled record, predicted from the 100 Hz record
    pred = expected_fit(tau, frame_avar_from_variogram(gamma, tau, f_r, F_U), weights, terms)
    n_fit = fit.terms["N"].value
    assert n_fit == pytest.approx(pred["N"], rel=0.02)
    # K does not move (within the fit's 1σ), and the parametric law says so
    k0, k1 = fit0.terms["K"], fit.terms["K"]
    assert k0.value and k1.value and k1.low and k1.high
    assert abs(k1.value / k0.value - 1) <= (k1.high - k1.low) / (2 * k1.value)
    own = SensorNoise(**{t: v.value for t, v in fit0.terms.items() if v.supported and v.value})
    law = mismatch_law(own, f_r, F_U, tau_s=tau, n_frames=y.size, fitted_terms=terms,
                       floor=fit.systematic_floor)
    assert law.k_ratio["K"] == pytest.approx(1.0, abs=0.05)
    if r < 1:
        # the parametric (white-to-ODR/2) law over-predicts the decimated N′ …
        assert n_fit < law.expected["N"]
        ref = refer_to_sensor({t: Estimate(fit.terms[t].value, fit.terms[t].low,  # type: ignore[arg-type]
                                           fit.terms[t].high) for t in terms},
                              frame_rate_hz=f_r, update_rate_hz=F_U, update_rate_stderr_hz=0.0,
                              n_frames=y.size, tau_s=tau, read_mode="burst",
                              floor=fit.systematic_floor)
        # … so the referred N comes out low, and the referral says why it can be
        assert ref.values["N"].value is not None and ref.values["N"].value < fit0.terms["N"].value
        assert any("white up to ODR/2" in n for n in ref.notes)
