"""IEEE 952 fit on the real ADIS16405 recording (100 Hz, 10⁶ samples, 3 axes; quantised to
3.33 mg; spectral lines at 0.56 Hz and its odd harmonics — see the data's SOURCE.md).

Skips only when the shared real-data folder is absent."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from benchctl.analysis.allan.deviation import AllanResult, allan
from benchctl.analysis.fit.ieee952 import fit_ieee952
from benchctl.analysis.fit.model import Ieee952Fit


def _realdata() -> Path:
    env = os.environ.get("BENCHCTL_SHARED")
    shared = Path(env) if env else Path(__file__).resolve().parents[2] / "shared"
    return shared / "realdata" / "adis16405_smac"


ADIS = _realdata()
AXES = ("x", "y", "z")

if not ADIS.is_dir():
    pytest.skip(f"real-data folder not available: {ADIS}", allow_module_level=True)


@pytest.fixture(scope="module")
def fits() -> dict[str, tuple[AllanResult, Ieee952Fit]]:
    data = np.loadtxt(ADIS / "adis16405_imu1_accel_g.csv", delimiter=",", skiprows=1)
    out = {}
    for k, axis in enumerate(AXES):
        av = allan(data[:, k], 100.0)  # default octave grid, τ = 0.01 … 1310.72 s
        out[axis] = (av, fit_ieee952(av))
    return out


def _ratio(av: AllanResult, fit: Ieee952Fit) -> np.ndarray:
    """Model / data ADEV at every τ of the grid."""
    return np.sqrt(fit.model_avar_g2(av.tau_s)) / av.adev_g


@pytest.mark.parametrize("axis", AXES)
def test_bias_instability_and_random_walk(
    fits: dict[str, tuple[AllanResult, Ieee952Fit]], axis: str
) -> None:
    av, fit = fits[axis]
    b = fit.terms["B"]
    assert b.supported and b.value is not None
    assert b.value == pytest.approx(float(av.adev_g.min()) / 0.664, rel=0.20)
    assert fit.terms["K"].supported  # the ADEV rises from ≈ 80 s to 1311 s
    assert fit.terms["N"].supported


@pytest.mark.parametrize("axis", AXES)
def test_inadequacy_is_flagged(
    fits: dict[str, tuple[AllanResult, Ieee952Fit]], axis: str
) -> None:
    _, fit = fits[axis]
    assert fit.chi2_per_dof > 3.0 and not fit.model_adequate
    assert any("power-law model does not describe the data" in w for w in fit.warnings)
    assert fit.systematic_floor > 0.05


@pytest.mark.parametrize("axis", ["x", "z"])
def test_model_follows_data_on_used_points(
    fits: dict[str, tuple[AllanResult, Ieee952Fit]], axis: str
) -> None:
    """Model/data ADEV within 0.7–1.3 at every τ the fit used; the excluded τ (the 0.56 Hz
    line bump at 0.64 s) is named in the warnings."""
    av, fit = fits[axis]
    used = np.isin(av.tau_s, fit.excluded_tau_s, invert=True)
    r = _ratio(av, fit)
    assert np.all((r[used] >= 0.7) & (r[used] <= 1.3)), r.round(2)
    assert 0.64 in fit.excluded_tau_s.round(2)
    assert any("0.64 s" in w for w in fit.warnings)


def test_model_follows_data_y_axis(fits: dict[str, tuple[AllanResult, Ieee952Fit]]) -> None:
    """y: within 0.7–1.3 at every τ up to 655 s (0.64 s, the line bump, excluded and named);
    at 1311 s (EDF 5: the data's own 68 % interval spans 0.8–1.55× its value) the model is
    1.9× the data — see the strict xfail below."""
    av, fit = fits["y"]
    r = _ratio(av, fit)
    short = (av.tau_s < 1000) & np.isin(av.tau_s, fit.excluded_tau_s, invert=True)
    assert np.all((r[short] >= 0.7) & (r[short] <= 1.3)), r.round(2)
    assert 0.64 in fit.excluded_tau_s.round(2)


@pytest.mark.xfail(strict=True, reason="y axis, τ = 1311 s: model/data 1.9 (acceptance: ≤ 1.3)")
def test_model_follows_data_y_axis_longest_tau(
    fits: dict[str, tuple[AllanResult, Ieee952Fit]],
) -> None:
    av, fit = fits["y"]
    assert _ratio(av, fit)[-1] <= 1.3
