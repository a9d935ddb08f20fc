"""Simulator noise terms (benchctl.sim.noise): streaming, compatibility, Allan levels."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from benchctl.analysis.allan.deviation import allan
from benchctl.analysis.spectrum.welch import welch_psd
from benchctl.sim.noise import NoiseGenerator, NoiseParams, generate

ALL = NoiseParams(
    white_ug_rthz=290,
    bias_instability_ug=40,
    random_walk_ug_rts=2,
    rate_ramp_ug_per_s=0.1,
    tones=({"frequency_hz": 5.0, "amplitude_ug": 100.0, "phase_rad": 0.3},),
)


def test_blocks_concatenate_seamlessly() -> None:
    g = NoiseGenerator(ALL, 100.0, np.random.default_rng(3))
    parts = [g.next(k) for k in (1000, 1, 0, 4999, 3)]
    whole = generate(ALL, 6003, 100.0, np.random.default_rng(3))
    np.testing.assert_allclose(np.concatenate(parts), whole, rtol=0, atol=1e-15)


def test_white_only_draws_what_it_always_drew() -> None:
    p = NoiseParams(white_ug_rthz=290.0)
    old = np.random.default_rng(5).standard_normal(1000) * (290.0 * 1e-6 * np.sqrt(400.0 / 2.0))
    np.testing.assert_array_equal(generate(p, 1000, 400.0, np.random.default_rng(5)), old)


def test_defaults_are_silent_and_negative_amplitudes_rejected() -> None:
    assert not generate(NoiseParams(), 100, 100.0, np.random.default_rng(0)).any()
    with pytest.raises(ValidationError):
        NoiseParams(bias_instability_ug=-1.0)
    with pytest.raises(ValidationError):
        NoiseParams(colour="pink")  # type: ignore[call-arg]


def test_white_density_is_one_sided_asd() -> None:
    y = generate(NoiseParams(white_ug_rthz=290.0), 1 << 18, 1000.0, np.random.default_rng(1))
    p = welch_psd(y, 1000.0, nperseg=4096)
    asd = np.median(np.sqrt(p.psd_g2_hz[10:-10])) * 1e6
    assert asd == pytest.approx(290.0, rel=0.03)


def test_flicker_floor_is_0664_b() -> None:
    y = generate(NoiseParams(bias_instability_ug=50.0), 1 << 21, 100.0, np.random.default_rng(2))
    a = allan(y, 100.0, ms=2 ** np.arange(2, 14))
    np.testing.assert_allclose(a.adev_g / (0.6643 * 50e-6), 1.0, atol=0.1)


def test_random_walk_and_ramp_levels() -> None:
    k = 5.0  # µg/√s: AVAR = K² τ / 3
    y = generate(NoiseParams(random_walk_ug_rts=k), 1 << 20, 100.0, np.random.default_rng(4))
    a = allan(y, 100.0, ms=np.array([10, 100, 1000]))
    np.testing.assert_allclose(a.avar_g2 / ((k * 1e-6) ** 2 * a.tau_s / 3.0), 1.0, atol=0.2)
    r = 0.2  # µg/s: AVAR = R² τ² / 2 exactly for a pure ramp
    y = generate(NoiseParams(rate_ramp_ug_per_s=r), 10_000, 100.0, np.random.default_rng(0))
    a = allan(y, 100.0, ms=np.array([1, 10, 100]))
    np.testing.assert_allclose(a.avar_g2, (r * 1e-6) ** 2 * a.tau_s**2 / 2.0, rtol=1e-6)


def test_tone_amplitude_and_frequency() -> None:
    p = NoiseParams(tones=({"frequency_hz": 12.5, "amplitude_ug": 200.0},))
    y = generate(p, 100_000, 100.0, np.random.default_rng(0))
    assert np.sqrt(2.0) * y.std() == pytest.approx(200e-6, rel=1e-3)
    spec = np.abs(np.fft.rfft(y))
    assert np.fft.rfftfreq(y.size, 0.01)[int(np.argmax(spec))] == pytest.approx(12.5, abs=0.01)
