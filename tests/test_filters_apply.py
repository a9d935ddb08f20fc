"""Filters against reference implementations, chunking, causality and identity settings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchctl.analysis.filters import _kernels as kern
from benchctl.analysis.filters import (
    apply_filter,
    noise_terms_from_fit,
    parse_filter_arg,
    steady_response,
)
from benchctl.analysis.filters.wavelet import sure_threshold

FS = 100.0


def _record(n: int, seed: int = 0, n_g_rthz: float = 2e-4, k_g_rts: float = 1e-5,
            offset_g: float = -1.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    white = n_g_rthz * math.sqrt(FS) * rng.standard_normal(n)
    walk = np.cumsum(k_g_rts / math.sqrt(FS) * rng.standard_normal(n))
    return white + walk + offset_g


def _regressors(x: np.ndarray, order: int, bias: float) -> np.ndarray:
    """Rows u[n] = [bias, x[n-1]-x[0], …, x[n-order]-x[0]] (zeros before the record)."""
    d = np.concatenate([np.zeros(order), x - x[0]])
    cols = [d[order - k : order - k + x.size] for k in range(1, order + 1)]
    return np.column_stack([np.full(x.size, bias), *cols])


def test_rls_equals_padasip() -> None:
    pa = pytest.importorskip("padasip")
    x = _record(3000, seed=1)
    spec = parse_filter_arg("rls:order=4,lam=0.995,delta_g2=1e-4,bias_g=1e-3")
    ref = pa.filters.FilterRLS(n=5, mu=0.995, eps=1e-4, w="zeros")
    y_ref, _, _ = ref.run(x - x[0], _regressors(x, 4, 1e-3))
    out = apply_filter(spec, x, FS).samples_g
    np.testing.assert_allclose(out, y_ref + x[0], rtol=0, atol=1e-12)


def test_nlms_equals_padasip() -> None:
    pa = pytest.importorskip("padasip")
    x = _record(3000, seed=2)
    spec = parse_filter_arg("lms:order=6,mu=0.2,eps_g2=1e-9,bias_g=2e-3")
    ref = pa.filters.FilterNLMS(n=7, mu=0.2, eps=1e-9, w="zeros")
    y_ref, _, _ = ref.run(x - x[0], _regressors(x, 6, 2e-3))
    out = apply_filter(spec, x, FS).samples_g
    np.testing.assert_allclose(out, y_ref + x[0], rtol=0, atol=1e-12)


def test_kalman_equals_filterpy() -> None:
    fk = pytest.importorskip("filterpy.kalman")
    z = _record(3000, seed=3)
    q, r = 1e-9, 4e-6
    kf = fk.KalmanFilter(dim_x=1, dim_z=1)
    kf.F[:] = 1.0
    kf.H[:] = 1.0
    kf.Q[:] = q
    kf.R[:] = r
    kf.x[:] = z[0]
    kf.P[:] = r  # diffuse prior after the first measurement
    ref = [z[0]]
    for v in z[1:]:
        kf.predict()
        kf.update(v)
        ref.append(float(kf.x[0, 0]))
    out = apply_filter(parse_filter_arg(f"kalman:q_g2={q},r_g2={r}"), z, FS)
    np.testing.assert_allclose(out.samples_g, ref, rtol=0, atol=1e-12)
    ss = steady_response(q, r, FS)
    assert out.details["gain"] == pytest.approx(ss["gain"])
    assert abs(kf.K[0, 0] - ss["gain"]) < 1e-6  # converged within the record


def test_kalman_from_fit_noise_mapping() -> None:
    """q = K²/fs and r = N²·fs (IEEE 952): T ≈ N/K for q ≪ r."""
    spec = parse_filter_arg("kalman:from_fit=true")
    out = apply_filter(spec, _record(2000), FS, noise_terms={"N": 2e-4, "K": 1e-5})
    assert out.details["q_g2"] == pytest.approx(1e-10 / FS)
    assert out.details["r_g2"] == pytest.approx(4e-8 * FS)
    assert out.details["time_constant_s"] == pytest.approx(2e-4 / 1e-5, rel=1e-3)
    with pytest.raises(ValueError, match="needs the record's fitted K"):
        apply_filter(spec, _record(100), FS, noise_terms={"N": 2e-4})


def test_noise_terms_from_fit_uses_upper_bound_when_unsupported() -> None:
    from benchctl.analysis.fit.model import NoiseTerm

    class _Fit:
        def __init__(self) -> None:
            self.terms = {
                "N": NoiseTerm("N", "g/√Hz", True, 2e-4, 1.9e-4, 2.1e-4, None),
                "K": NoiseTerm("K", "g/√s", False, None, None, None, 3e-6),
            }

    assert noise_terms_from_fit(_Fit()) == {"N": 2e-4, "K": 3e-6}


@pytest.mark.parametrize("text", ["rls", "lms:mu=0.1", "kalman:q_g2=1e-10,r_g2=4e-6"])
def test_chunked_equals_whole_and_int_sources_scale(text: str) -> None:
    lsb = np.round(_record(20000, seed=4) * 256).astype(np.int16)
    spec = parse_filter_arg(text)
    whole = apply_filter(spec, lsb, FS, scale=1 / 256).samples_g
    chunked = apply_filter(spec, lsb, FS, scale=1 / 256, chunk=1024).samples_g
    np.testing.assert_array_equal(whole, chunked)
    assert whole.dtype == np.float64 and whole.size == lsb.size


def test_python_fallback_kernels_equal_compiled() -> None:
    x = _record(500, seed=5)
    out_c, out_p = np.empty_like(x), np.empty_like(x)
    for fn_c, fn_p in ((kern.rls_block, kern._rls_block),):
        state_c = (np.zeros(3), np.zeros(4), np.eye(4) * 1e6)
        state_p = (np.zeros(3), np.zeros(4), np.eye(4) * 1e6)
        fn_c(x, out_c, x[0], 1e-3, 0.99, *state_c, 4e6)
        fn_p(x, out_p, x[0], 1e-3, 0.99, *state_p, 4e6)
        np.testing.assert_allclose(out_c, out_p, rtol=0, atol=1e-13)
    kern.nlms_block(x, out_c, x[0], 1e-3, 0.1, 1e-12, np.zeros(3), np.zeros(4))
    kern._nlms_block(x, out_p, x[0], 1e-3, 0.1, 1e-12, np.zeros(3), np.zeros(4))
    np.testing.assert_allclose(out_c, out_p, rtol=0, atol=1e-13)
    kern.kalman_rw_block(x, out_c, 1e-9, 1e-6, np.zeros(3))
    kern._kalman_rw_block(x, out_p, 1e-9, 1e-6, np.zeros(3))
    np.testing.assert_allclose(out_c, out_p, rtol=0, atol=1e-13)


@pytest.mark.parametrize("text", ["rls", "lms", "kalman:q_g2=1e-10,r_g2=4e-6"])
def test_causal_filters_do_not_see_the_future(text: str) -> None:
    x = _record(4000, seed=6)
    y = x.copy()
    y[2500:] += 0.01
    spec = parse_filter_arg(text)
    a, b = apply_filter(spec, x, FS), apply_filter(spec, y, FS)
    assert a.causal
    np.testing.assert_array_equal(a.samples_g[:2500], b.samples_g[:2500])


def test_wavelet_is_not_causal() -> None:
    x = _record(4096, seed=7)
    y = x.copy()
    y[2500:] += 0.01
    spec = parse_filter_arg("wavelet")
    a, b = apply_filter(spec, x, FS), apply_filter(spec, y, FS)
    assert not a.causal
    assert np.max(np.abs(a.samples_g[2400:2500] - b.samples_g[2400:2500])) > 1e-4


@pytest.mark.parametrize("text", [
    "rls:order=0", "lms:order=0", "kalman:q_g2=1e-10,r_g2=0", "kalman:q_g2=0,r_g2=0",
    "wavelet:scale=0", "wavelet:scale=0,level=null,threshold=sure,extension=symmetric",
])
def test_identity_settings_pass_the_input(text: str) -> None:
    x = _record(10007, seed=8)  # odd length: the wavelet's periodization pads and trims
    out = apply_filter(parse_filter_arg(text), x, FS)
    assert out.identity
    assert np.max(np.abs(out.samples_g - x)) <= 1e-12
    assert "identity" in out.description
    assert "samples_g" not in out.to_dict()


def test_wavelet_threshold_details() -> None:
    x = _record(1 << 16, seed=9, k_g_rts=0.0)
    out = apply_filter(parse_filter_arg("wavelet:level=5"), x, FS)
    sigma = 2e-4 * math.sqrt(FS)
    assert out.details["sigma_g"][0] == pytest.approx(sigma, rel=0.02)
    assert out.details["threshold_g"][0] == pytest.approx(
        out.details["sigma_g"][0] * math.sqrt(2 * math.log(x.size)))
    assert min(out.details["fraction_zeroed"]) > 0.99  # white noise: (nearly) all removed
    assert out.details["approximation_band_hz"] == FS / 2**6
    # SURE on pure noise is the universal threshold (hybrid rule); on a dense signal lower
    rng = np.random.default_rng(0)
    noise = rng.standard_normal(4096)
    assert sure_threshold(noise) == pytest.approx(math.sqrt(2 * math.log(4096)))
    assert sure_threshold(noise + 3.0) < math.sqrt(2 * math.log(4096))


@pytest.mark.parametrize("text", ["rls:lam=0.99", "lms", "kalman:q_g2=1e-10,r_g2=4e-6",
                                  "wavelet"])
def test_constant_and_quantised_records_stay_finite(text: str) -> None:
    """No excitation (a held, quantised record) must not blow up RLS's P (forgetting)."""
    spec = parse_filter_arg(text)
    const = np.full(200_000, -1.0)
    out = apply_filter(spec, const, FS).samples_g
    np.testing.assert_allclose(out, -1.0, rtol=0, atol=1e-12)
    steps = np.repeat(np.round(_record(20_000, seed=10) * 256) / 256, 10)  # held LSB values
    out = apply_filter(spec, steps, FS).samples_g
    assert np.all(np.isfinite(out)) and np.max(np.abs(out - steps)) < 0.05
