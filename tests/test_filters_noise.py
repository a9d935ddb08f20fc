"""What each filter does to the IEEE 952 terms, measured with analyze_samples (Monte Carlo).

Synthetic records (numpy, fixed seeds; not benchctl.sim): white N = 200 µg/√Hz + random walk
K = 10 µg/√s at 100 Hz. Expected physics: a low-pass-like filter (Kalman, wavelet, RLS/LMS
predictors) lowers the white noise where it removes bandwidth — PSD density and short-τ ADEV,
and so the N of a full-range fit — but leaves the long-τ ADEV, hence every term fitted at
τ ≥ its ``tau_unchanged_s``, unchanged (K within its CI). Ratios measured here are quoted in
docs/analysis/filters.md.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import benchctl
from benchctl.analysis import AnalysisSettings, RecordingAnalysis, analyze_samples
from benchctl.analysis.filters import (
    apply_filter,
    filter_response,
    noise_terms_from_fit,
    parse_filter_arg,
)

FS = 100.0
N_TRUE = 200e-6  # g/√Hz
K_TRUE = 10e-6  # g/√s
BASE: dict[str, Any] = {"tau_grid": "dense", "tau_per_decade": 8, "fit_terms": ("N", "B", "K")}
SHARED = Path(os.environ.get("BENCHCTL_SHARED")
              or Path(benchctl.__file__).resolve().parents[1].parent / "shared")
ADIS = SHARED / "realdata" / "adis16405_smac" / "adis16405_imu1_accel_g.csv"


def _record(hours: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    n = int(hours * 3600 * FS)
    white = N_TRUE * math.sqrt(FS) * rng.standard_normal(n)
    return white + np.cumsum(K_TRUE / math.sqrt(FS) * rng.standard_normal(n)) - 1.0


def _analyse(x: np.ndarray, **extra: Any) -> RecordingAnalysis:
    return analyze_samples(x, FS, settings=AnalysisSettings(**BASE, **extra))


def _level(r: RecordingAnalysis, name: str) -> float:
    """A term's value, or its upper bound when the data do not support it (g units)."""
    assert r.fit is not None
    t = r.fit.terms[name]
    v = t.value if t.supported else t.upper_bound
    assert v is not None
    return v


@dataclass
class _Case:
    raw: RecordingAnalysis
    full: RecordingAnalysis
    raw_long: RecordingAnalysis
    long: RecordingAnalysis
    tau_min_s: float


@pytest.fixture(scope="module")
def record() -> tuple[np.ndarray, RecordingAnalysis]:
    x = _record(2.0, seed=2024)
    return x, _analyse(x)


def _case(record: tuple[np.ndarray, RecordingAnalysis], text: str) -> _Case:
    x, raw = record
    spec = parse_filter_arg(text)
    resp = filter_response(spec, FS, n_g_rthz=N_TRUE, k_g_rts=K_TRUE)
    assert resp.tau_unchanged_s is not None
    y = apply_filter(spec, x, FS, noise_terms=noise_terms_from_fit(raw.fit)).samples_g
    lo = resp.tau_unchanged_s
    return _Case(raw, _analyse(y), _analyse(x, fit_min_tau_s=lo), _analyse(y, fit_min_tau_s=lo),
                 lo)


def _report(text: str, c: _Case) -> str:
    def r(a: RecordingAnalysis, b: RecordingAnalysis, k: str) -> str:
        return f"{_level(a, k) / _level(b, k):.3g}"

    return (f"{text}: density ×{c.full.noise_density_ug_rthz / c.raw.noise_density_ug_rthz:.3g}"
            f", full-range N ×{r(c.full, c.raw, 'N')}, K ×{r(c.full, c.raw, 'K')}; "
            f"τ ≥ {c.tau_min_s:g} s: K ×{r(c.long, c.raw_long, 'K')}, "
            f"B ×{r(c.long, c.raw_long, 'B')}")


@pytest.mark.slow
@pytest.mark.parametrize("text", ["kalman:from_fit=true", "wavelet", "rls", "lms"])
def test_low_pass_filters_lower_n_and_keep_k(
    record: tuple[np.ndarray, RecordingAnalysis], text: str
) -> None:
    c = _case(record, text)
    print(_report(text, c))
    raw_n = _level(c.raw, "N")
    assert raw_n == pytest.approx(N_TRUE, rel=0.02)
    # bandwidth removed: the white density (1–20 Hz) and the full-range N drop ≥ 7×
    assert c.full.noise_density_ug_rthz < 0.15 * c.raw.noise_density_ug_rthz
    assert _level(c.full, "N") < 0.15 * raw_n
    assert c.full.allan.adev_g[0] < 0.15 * c.raw.allan.adev_g[0]
    # far above the filter's time constant the random walk is untouched: K within its CI
    k_raw, k_f = c.raw_long.fit.terms["K"], c.long.fit.terms["K"]  # type: ignore[union-attr]
    assert k_raw.supported and k_f.supported
    assert k_raw.low <= k_f.value <= k_raw.high  # type: ignore[operator]
    assert k_f.value == pytest.approx(k_raw.value, rel=0.03)
    # and no bias instability is created or removed there
    assert _level(c.long, "B") == pytest.approx(_level(c.raw_long, "B"), rel=0.05)
    n_raw_long, n_long = c.raw_long.fit.terms["N"], c.long.fit.terms["N"]  # type: ignore[union-attr]
    if n_raw_long.supported and n_long.supported:
        assert n_raw_long.low <= n_long.value <= n_raw_long.high  # type: ignore[operator]


@pytest.mark.slow
def test_deep_wavelet_also_removes_the_random_walk(
    record: tuple[np.ndarray, RecordingAnalysis],
) -> None:
    """Thresholding every level (level: null) zeroes the coarse details where the random walk
    lives as well: K drops below its CI — not a low-pass any more."""
    x, raw = record
    y = apply_filter(parse_filter_arg("wavelet:level=null"), x, FS).samples_g
    out = _analyse(y)
    k_raw = raw.fit.terms["K"]  # type: ignore[union-attr]
    print(f"wavelet:level=null: K ×{_level(out, 'K') / _level(raw, 'K'):.3g}")
    assert _level(out, "K") < k_raw.low  # type: ignore[operator]


IDENTITY = ["rls:order=0", "lms:order=0,mu=0.5", "kalman:q_g2=1e-10,r_g2=0",
            "wavelet:scale=0", "wavelet:scale=0,threshold=sure,mode=hard,level=10"]


def _close(a: float | None, b: float | None) -> bool:
    if a is None or b is None:
        return a is b
    return abs(a - b) <= 1e-9 * max(abs(a), abs(b), 1e-300)


@pytest.mark.slow
def test_identity_settings_leave_every_term_unchanged() -> None:
    x = _record(0.5, seed=7)
    raw = _analyse(x)
    assert raw.fit is not None
    for text in IDENTITY:
        y = apply_filter(parse_filter_arg(text), x, FS)
        assert y.identity, text
        assert np.max(np.abs(y.samples_g - x)) <= 1e-9
        out = _analyse(y.samples_g)
        assert out.fit is not None
        for name, t in raw.fit.terms.items():
            u = out.fit.terms[name]
            assert t.supported == u.supported, (text, name)
            for f in ("value", "low", "high", "upper_bound"):
                assert _close(getattr(t, f), getattr(u, f)), (text, name, f)
        assert _close(raw.noise_density_ug_rthz, out.noise_density_ug_rthz)
        np.testing.assert_allclose(out.allan.adev_g, raw.allan.adev_g, rtol=1e-9)


@pytest.mark.slow
@pytest.mark.skipif(not ADIS.parent.is_dir(), reason=f"{ADIS.parent} not present")
def test_adis16405_kalman_from_its_own_fit() -> None:
    """docs/analysis/filters.md example: the shared ADIS16405 recording (x, 100 Hz, 1e6 samples)."""
    x = np.loadtxt(ADIS, delimiter=",", skiprows=1, usecols=0)
    raw = _analyse(x)
    terms = noise_terms_from_fit(raw.fit)
    spec = parse_filter_arg("kalman:from_fit=true")
    y = apply_filter(spec, x, FS, noise_terms=terms)
    assert y.details["time_constant_s"] == pytest.approx(terms["N"] / terms["K"], rel=0.01)
    lo = filter_response(spec, FS, n_g_rthz=terms["N"], k_g_rts=terms["K"]).tau_unchanged_s
    assert lo is not None
    full = _analyse(y.samples_g)
    raw_long = _analyse(x, fit_min_tau_s=lo)
    long = _analyse(y.samples_g, fit_min_tau_s=lo)
    print(f"ADIS16405 x: N {terms['N'] * 1e6:.4g} µg/√Hz, K {terms['K'] * 1e6:.4g} µg/√s, "
          f"T {y.details['time_constant_s']:.3g} s, density "
          f"×{full.noise_density_ug_rthz / raw.noise_density_ug_rthz:.3g}, τ ≥ {lo:g} s: K "
          f"{_level(raw_long, 'K') * 1e6:.4g} → {_level(long, 'K') * 1e6:.4g} µg/√s")
    assert full.noise_density_ug_rthz < 0.01 * raw.noise_density_ug_rthz
    k_raw, k_f = raw_long.fit.terms["K"], long.fit.terms["K"]  # type: ignore[union-attr]
    assert k_raw.supported and k_f.supported
    assert k_raw.low <= k_f.value <= k_raw.high  # type: ignore[operator]
