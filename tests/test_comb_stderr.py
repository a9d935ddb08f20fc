"""Standard error of the comb spacing (``Comb.spacing_stderr_hz``, the report's
``peak_spacing`` uncertainty): ± 1 s.e. covers the true spacing in 68.3 % of records.

The records come from this file's own generator (numpy sines at k·Δ in white noise): four
comb types (flat 10 dB, 20 dB decaying as 1/k, 6 dB with many teeth, 15 dB with 4–7 teeth),
spacings drawn uniformly in 2–20 Hz at 1000 Hz, 20 s records."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import t as student_t

from benchctl.analysis.comb.detect import psd_peak_interval, spacing_stderr_hz
from benchctl.analysis.comb.psd import comb_nperseg

FS = 1000.0  # Hz
N = 20_000  # 20 s
#: (prominence dB of tooth 1, decay exponent, fewest teeth, most teeth + 1)
TYPES = [(10.0, 0.0, 6, 30), (20.0, 1.0, 6, 30), (6.0, 0.0, 15, 40), (15.0, 0.0, 4, 8)]


def _record(rng: np.random.Generator, spacing: float, teeth: int, prom_db: float,
            decay: float) -> np.ndarray:
    """White noise (one-sided 1 g²/Hz) plus sines at k·spacing, tooth k ``prom_db`` −
    10·decay·log10(k) dB above the floor of the comb PSD (Hann, ENBW 1.5 fs/nperseg)."""
    nperseg = comb_nperseg(N, FS, None)
    y = math.sqrt(FS / 2.0) * rng.standard_normal(N)
    t = np.arange(N) / FS
    for k in range(1, teeth + 1):
        p = prom_db - decay * 10.0 * math.log10(k)
        amp = math.sqrt(2.0 * 10.0 ** (p / 10.0) * 1.5 * FS / nperseg)
        y += amp * np.sin(2.0 * np.pi * k * spacing * t + rng.uniform(0.0, 2.0 * np.pi))
    return y


def test_stderr_is_the_leverage_corrected_sandwich_times_student() -> None:
    k = np.array([1.0, 2.0, 3.0, 5.0])
    r = np.array([0.01, -0.02, 0.015, -0.004])
    kk = float(k @ k)
    h = k * k / kk
    want = math.sqrt(float(np.sum(k * k * r * r / (1 - h) ** 2))) / kk * student_t.ppf(0.8415, 3)
    assert spacing_stderr_hz(k, r, 0.1) == pytest.approx(want)
    assert spacing_stderr_hz(k, np.zeros(4), 0.1) == pytest.approx(1e-4 / math.sqrt(kk))
    assert spacing_stderr_hz(k[:1], r[:1], 0.1) == math.inf


@pytest.mark.slow
def test_one_standard_error_covers_68_percent() -> None:
    """120 records (30 per comb type). Measured over 800 records (seeds 7–10 of the same
    generator): 68.7 % ± 1.6 pooled, 66–72 % per type (± 3.3). The old error (residual
    variance at least resolution²/12 per tooth) covered 89–100 %: 3–4 times too large."""
    rng = np.random.default_rng(19)
    hits = n = 0
    for i in range(120):
        prom, decay, lo, hi = TYPES[i % len(TYPES)]
        spacing = float(rng.uniform(2.0, 20.0))
        c = psd_peak_interval(_record(rng, spacing, int(rng.integers(lo, hi)), prom, decay), FS)
        assert c.found and c.spacing_hz == pytest.approx(spacing, rel=0.01)
        assert c.spacing_stderr_hz is not None and 0 < c.spacing_stderr_hz < math.inf
        hits += abs(c.spacing_hz - spacing) <= c.spacing_stderr_hz
        n += 1
    cover = hits / n
    se = math.sqrt(0.683 * 0.317 / n)  # 4.2 %
    assert abs(cover - 0.683) <= 3 * se, (cover, se)
