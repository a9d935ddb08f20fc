"""IEEE Std 952 noise-term fit and the bench's polynomial model on simulated records."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchctl.analysis.allan.deviation import allan
from benchctl.analysis.fit.ieee952 import fit_bench_poly, fit_ieee952
from benchctl.sim.noise import NoiseParams, generate

FS = 100.0


def _fit(params: NoiseParams, n: int, seed: int):  # type: ignore[no-untyped-def]
    y = generate(params, n, FS, np.random.default_rng(seed))
    return fit_ieee952(allan(y, FS, grid="dense", per_decade=8))


@pytest.mark.parametrize("seed", [1, 2])
def test_white_and_bias_instability(seed: int) -> None:
    f = _fit(NoiseParams(white_ug_rthz=300.0, bias_instability_ug=50.0), 1 << 22, seed)
    assert f.white_density_one_sided_ug_rthz == pytest.approx(300.0, rel=0.05)
    n = f.terms["N"]
    assert n.supported and n.value == pytest.approx(300e-6 / math.sqrt(2), rel=0.05)
    assert n.low is not None and n.high is not None and n.low < n.value < n.high
    b = f.terms["B"]
    assert b.supported and b.value == pytest.approx(50e-6, rel=0.25)
    for absent in ("K", "R", "Q"):
        t = f.terms[absent]
        assert not t.supported and t.value is None and t.upper_bound is not None


def test_acceleration_random_walk() -> None:
    f = _fit(NoiseParams(white_ug_rthz=300.0, random_walk_ug_rts=10.0), 1 << 22, 3)
    assert f.terms["K"].supported
    assert f.terms["K"].value == pytest.approx(10e-6, rel=0.25)
    assert f.white_density_one_sided_ug_rthz == pytest.approx(300.0, rel=0.05)
    assert f.terms["K"].unit == "g/√s"


def test_rate_ramp() -> None:
    f = _fit(NoiseParams(white_ug_rthz=300.0, rate_ramp_ug_per_s=0.05), 1 << 22, 4)
    assert f.terms["R"].supported
    assert f.terms["R"].value == pytest.approx(0.05e-6, rel=0.10)
    assert f.white_density_one_sided_ug_rthz == pytest.approx(300.0, rel=0.05)


def test_unsupported_term_bound_is_consistent() -> None:
    f = _fit(NoiseParams(white_ug_rthz=300.0), 1 << 20, 3)
    b = f.terms["B"]
    assert not b.supported
    # a flicker floor at the bound would still fit under the largest-τ ADEV upper limits
    assert b.upper_bound is not None and 0.6643 * b.upper_bound < 300e-6 / math.sqrt(2)
    model = f.model_avar_g2(np.array([1.0, 10.0]))
    np.testing.assert_allclose(model, (300e-6) ** 2 / 2 / np.array([1.0, 10.0]), rtol=0.05)


def test_bench_polynomial_recovers_exact_model() -> None:
    y = generate(NoiseParams(white_ug_rthz=300.0), 1 << 18, FS, np.random.default_rng(6))
    av = allan(y, FS, grid="dense", per_decade=10)
    a = (1e-7, 2e-5, 3e-5, 4e-8, 5e-11)
    exact = sum(a[i] * av.tau_s ** (i - 2) for i in range(5))
    object.__setattr__(av, "adev_g", exact)  # a record whose ADEV is exactly the bench model
    fit = fit_bench_poly(av)
    got = (fit.a1_g_s2, fit.a2_g_s, fit.a3_g, fit.a4_g_per_s, fit.a5_g_per_s2)
    np.testing.assert_allclose(got, a, rtol=1e-6)
    assert fit.rms_residual_g < 1e-12
    np.testing.assert_allclose(fit.model_adev_g(av.tau_s), exact, rtol=1e-6)


def test_fit_range_and_term_selection() -> None:
    y = generate(NoiseParams(white_ug_rthz=300.0), 1 << 16, FS, np.random.default_rng(7))
    av = allan(y, FS)
    f = fit_ieee952(av, terms=("N",), tau_min_s=0.1, tau_max_s=10.0)
    assert set(f.terms) == {"N"} and f.tau_min_s >= 0.1 and f.tau_max_s <= 10.0
    with pytest.raises(ValueError, match="unknown noise terms"):
        fit_ieee952(av, terms=("X",))
    with pytest.raises(ValueError, match="not enough"):
        fit_ieee952(av, tau_min_s=1e6)


def _white_record(n: int, seed: int, fs: float = 10.0) -> np.ndarray:
    # independent of the simulator: N = 100 µg/√Hz white acceleration
    return 100e-6 * math.sqrt(fs) * np.random.default_rng(seed).standard_normal(n)


def test_white_noise_is_adequate_and_bounds_the_rest() -> None:
    f = fit_ieee952(allan(_white_record(1 << 18, 21), 10.0))
    assert f.model_adequate and not f.warnings and f.excluded_tau_s.size == 0
    assert f.chi2_per_dof < 3.0 and f.systematic_floor == pytest.approx(0.02)
    n_free = sum(t.supported for t in f.terms.values())
    assert f.dof == f.n_points - n_free
    assert f.terms["N"].supported and f.terms["N"].value == pytest.approx(100e-6, rel=0.03)
    for name in ("Q", "B", "K", "R"):
        t = f.terms[name]
        assert not t.supported and t.upper_bound is not None and t.upper_bound > 0
        assert t.lr_statistic is not None and t.lr_statistic >= 0
    d = f.to_dict()
    assert {"model_adequate", "systematic_floor", "excluded_tau_s", "warnings"} <= set(d)
    assert "lr_statistic" in d["terms"]["B"]


def test_spectral_line_flags_the_model() -> None:
    # a 0.5 Hz line 5× the white noise floor: the ADEV bump at τ ≈ 1 s is no power law
    fs = 10.0
    n = 1 << 18
    y = _white_record(n, 22, fs) + 3e-4 * np.sin(2 * np.pi * 0.5 * np.arange(n) / fs)
    av = allan(y, fs)
    f = fit_ieee952(av)
    assert not f.model_adequate
    assert f.chi2_per_dof > 3.0
    assert any("power-law model does not describe the data" in w for w in f.warnings)
    assert f.excluded_tau_s.size >= 1
    assert any("left out of the fit" in w for w in f.warnings)
    # the bump is what was left out: τ within a factor 4 of the half period (1 s)
    assert np.all((f.excluded_tau_s > 0.25) & (f.excluded_tau_s < 4.0)), f.excluded_tau_s


def test_bench_poly_negative_coefficients_are_flagged() -> None:
    """Issue 19: OLS on ADEV of white noise gives negative coefficients (noise levels cannot
    be negative); each one is named in ``warnings`` (main: warnings always empty)."""
    rng = np.random.default_rng(21)
    f = fit_bench_poly(allan(300e-6 * rng.standard_normal(1 << 18), FS))
    coef = (f.a1_g_s2, f.a2_g_s, f.a3_g, f.a4_g_per_s, f.a5_g_per_s2)
    negative = [i + 1 for i, v in enumerate(coef) if v < 0]
    assert negative  # the case is meaningful
    flagged = [w for w in f.warnings if w.startswith("bench model coefficient")]
    assert len(flagged) == 1  # one sentence names them all
    for i in range(1, 6):
        assert (f"a{i} = -" in flagged[0]) == (i in negative), flagged[0]
    tau = np.array([f.tau_min_s, f.tau_max_s])
    positive = np.all(f.model_adev_g(np.geomspace(*tau, 50)) > 0)
    assert positive or any("not positive" in w for w in f.warnings)


def test_contradicted_term_is_named_in_the_warnings() -> None:
    """A record whose AVAR is lifted 9× over 0.02–0.64 s (torn-read-like content) and white
    elsewhere: the only supported term, N, alone lies far above the data at the white τ; it is
    kept at the largest value those points allow and the warnings say so (main: only the
    χ²/dof sentence, the reduced N shown as a plain supported value)."""
    fs = 100.0
    y = 300e-6 * np.random.default_rng(3).standard_normal(1 << 13)
    av = allan(y, fs)
    lifted = np.where((av.tau_s >= 0.02) & (av.tau_s <= 0.7), 9.0, 1.0) * av.avar_g2
    object.__setattr__(av, "avar_g2", lifted)
    object.__setattr__(av, "adev_g", np.sqrt(lifted))
    f = fit_ieee952(av)
    assert not f.model_adequate
    said = [w for w in f.warnings if "alone lies far above the data" in w]
    assert len(said) == 1 and said[0].startswith("N = ") and "kept at N = " in said[0]
    assert "1.28 s" in said[0] and "0.32 s" not in said[0]  # the white τ, not the lifted ones
    n = f.terms["N"]
    assert n.supported and n.value is not None
    n_true = 300e-6 / math.sqrt(fs)  # g/√Hz
    assert n_true < n.value < 2.0 * n_true  # reduced towards the white τ, not the lifted ones
