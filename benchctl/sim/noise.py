"""Noise terms of the simulated sensor (pure numpy, seeded by the caller's Generator).

All amplitudes are in physical units per axis; the generator returns acceleration in g at the
sensor's *update* instants (one value per update, sample rate ``fs_hz`` = true update rate).

Interface contract (used by :mod:`benchctl.sim.sensor`): ``NoiseParams`` is a pydantic model
parsed from the bench config's ``simulator.noise.<axis>`` section. Two ways to draw noise:

* ``generate(params, n, fs_hz, rng) -> np.ndarray`` — ``(n,)`` float64 in g, one shot.
* ``NoiseGenerator(params, fs_hz, rng)`` with ``.next(n) -> np.ndarray`` — stateful, for long
  streams produced in blocks (e.g. 12 h at 3200 Hz). Consecutive ``next`` blocks concatenate
  seamlessly: ``g.next(a)`` then ``g.next(b)`` equals one ``next(a + b)`` of a generator built
  from an identically seeded ``rng`` (to floating-point rounding of the flicker filters), for any
  block sizes. ``generate(params, n, fs_hz, rng)`` is exactly ``NoiseGenerator(...).next(n)``.
  Create one generator per axis and keep it for the life of the simulated device.

Terms (IEEE Std 952 names; every amplitude defaults to 0 = term off):

==================  ======================  ===========================================
field               unit                    Allan variance contribution
==================  ======================  ===========================================
white_ug_rthz       µg/√Hz (one-sided ASD)  white_² / (2 τ)  (IEEE N = white / √2)
bias_instability_ug µg  (IEEE B)            (2 ln 2 / π) B²   (flat floor 0.664 B)
random_walk_ug_rts  µg/√s (IEEE K)          K² τ / 3
rate_ramp_ug_per_s  µg/s  (IEEE R)          R² τ² / 2
tones               µg peak, Hz, rad        sinusoids (no power-law AVAR)
==================  ======================  ===========================================

White noise keeps the original behaviour (``rng.standard_normal`` scaled to the band 0…fs/2), so
a white-only configuration draws exactly what it always drew. The other random terms draw from
child generators spawned from ``rng`` (``rng.spawn``), which do not advance ``rng``'s own stream.

Flicker (bias instability) is white noise through a cascade of first-order pole–zero sections
(Keshner's 1/f synthesis): poles spaced ``flicker_poles_per_decade`` per decade from
``flicker_min_hz`` to fs/2, a zero half-way (geometrically) above each pole, matched-z mapped,
so the one-sided PSD is ``h / f`` (``h = B² / π``) across the band with a small ripple
(< ±0.5 dB at 2 sections per decade); the gain is set on the band's geometric mean. One normal
per sample (cheap for 12-hour streams); the filter (``scipy.signal.sosfilt``) carries its state
across blocks and starts from rest (increments, hence Allan variance, are unaffected).
Random walk: cumulative sum of white steps of standard deviation ``K / √fs`` (state carried).
Rate ramp: ``R · t`` with ``t = k / fs`` counted from the generator's first sample.
Tones: ``A · sin(2π f t + φ)`` on the same time base.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


class Tone(BaseModel):
    """One sinusoidal line: ``amplitude_ug · sin(2π · frequency_hz · t + phase_rad)``."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    frequency_hz: float = Field(gt=0, description="tone frequency, Hz")
    amplitude_ug: float = Field(ge=0, description="peak amplitude, µg")
    phase_rad: float = Field(0.0, description="phase at t = 0, rad")


class NoiseParams(BaseModel):
    """Noise of one axis. Densities are one-sided; coefficients follow IEEE Std 952."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    white_ug_rthz: float = Field(
        0.0, ge=0, description="white noise density, one-sided ASD, µg/√Hz (band-limited to fs/2)"
    )
    bias_instability_ug: float = Field(
        0.0, ge=0, description="flicker (bias instability) coefficient B, µg; ADEV floor 0.664·B"
    )
    random_walk_ug_rts: float = Field(
        0.0, ge=0, description="acceleration random walk K, µg/√s (AVAR K²τ/3)"
    )
    rate_ramp_ug_per_s: float = Field(
        0.0, description="rate ramp (linear drift) R, µg/s (AVAR R²τ²/2)"
    )
    tones: tuple[Tone, ...] = Field(
        (), description="sinusoidal lines (frequency, amplitude, phase)"
    )
    flicker_min_hz: float = Field(
        1e-6, gt=0, description="lowest corner of the flicker bank, Hz (flicker is 1/f above it)"
    )
    flicker_poles_per_decade: float = Field(
        2.0, ge=1.0, le=10.0, description="AR(1) corners per decade in the flicker bank"
    )


def _spawn(rng: np.random.Generator, k: int) -> list[np.random.Generator]:
    """``k`` independent child generators that leave ``rng``'s own stream untouched."""
    try:
        return list(rng.spawn(k))
    except (TypeError, ValueError, AttributeError):  # bit generator without a SeedSequence
        seeds = np.random.SeedSequence(int(rng.bit_generator.random_raw() & (2**63 - 1)))
        return [np.random.default_rng(s) for s in seeds.spawn(k)]


class NoiseGenerator:
    """Stateful noise source for one axis: ``next(n)`` returns the next ``n`` samples in g.

    ``params``: the axis' :class:`NoiseParams`; ``fs_hz``: sample (true update) rate, Hz;
    ``rng``: the caller's seeded ``numpy.random.Generator``.
    """

    def __init__(self, params: NoiseParams, fs_hz: float, rng: np.random.Generator) -> None:
        if fs_hz <= 0:
            raise ValueError(f"fs_hz must be positive, got {fs_hz!r}")
        self.params = params
        self.fs_hz = float(fs_hz)
        self._rng = rng
        self._k = 0  # samples produced so far (time base of ramp and tones)
        child_flicker, child_rw = _spawn(rng, 2) if self._needs_children() else (None, None)
        self._flicker_rng = child_flicker
        self._rw_rng = child_rw
        self._rw_level_g = 0.0
        self._sos = np.zeros((0, 6))
        self._zi = np.zeros((0, 2))
        self._flicker_gain = 0.0
        if params.bias_instability_ug > 0 and child_flicker is not None:
            self._init_flicker(child_flicker)

    def _needs_children(self) -> bool:
        p = self.params
        return p.bias_instability_ug > 0 or p.random_walk_ug_rts > 0

    def _init_flicker(self, rng: np.random.Generator) -> None:
        p = self.params
        f_hi = self.fs_hz / 2.0
        f_lo = min(p.flicker_min_hz, f_hi / 100.0)
        n_poles = max(2, math.ceil(math.log10(f_hi / f_lo) * p.flicker_poles_per_decade) + 1)
        poles_hz = np.geomspace(f_lo, f_hi, n_poles)
        ratio = poles_hz[1] / poles_hz[0]
        zeros_hz = poles_hz * math.sqrt(ratio)
        a = np.exp(-2.0 * math.pi * poles_hz / self.fs_hz)
        b = np.exp(-2.0 * math.pi * zeros_hz / self.fs_hz)
        sos = np.zeros((n_poles, 6))
        sos[:, 0] = 1.0
        sos[:, 1] = -b
        sos[:, 3] = 1.0
        sos[:, 4] = -a
        # gain: one-sided PSD of the output = gain² |H(f)|² · 2/fs must equal h/f mid-band
        h = (p.bias_instability_ug * 1e-6) ** 2 / math.pi
        f_chk = np.geomspace(f_lo * 30.0, f_hi / 30.0, 64)
        from scipy.signal import sosfreqz  # on use: `benchctl validate` imports this module

        _, resp = sosfreqz(sos, worN=f_chk, fs=self.fs_hz)
        level = np.abs(resp) ** 2 * 2.0 / self.fs_hz * f_chk
        self._flicker_gain = math.sqrt(h / float(np.exp(np.mean(np.log(level)))))
        self._sos = sos
        self._zi = np.zeros((n_poles, 2))

    def _flicker(self, n: int) -> np.ndarray:
        assert self._flicker_rng is not None
        e = self._flicker_rng.standard_normal(n) * self._flicker_gain
        from scipy.signal import sosfilt

        y, self._zi = sosfilt(self._sos, e, zi=self._zi)
        return y

    def next(self, n: int) -> np.ndarray:
        """The next ``n`` noise samples, float64, in g."""
        if n < 0:
            raise ValueError(f"n must be >= 0, got {n!r}")
        p = self.params
        out = np.zeros(n)
        if p.white_ug_rthz > 0:
            sigma_g = p.white_ug_rthz * 1e-6 * math.sqrt(self.fs_hz / 2.0)
            out += self._rng.standard_normal(n) * sigma_g
        if n == 0:
            return out
        if self._sos.shape[0]:
            out += self._flicker(n)
        if p.random_walk_ug_rts > 0:
            assert self._rw_rng is not None
            step = p.random_walk_ug_rts * 1e-6 / math.sqrt(self.fs_hz)
            walk = np.cumsum(self._rw_rng.standard_normal(n) * step) + self._rw_level_g
            self._rw_level_g = float(walk[-1])
            out += walk
        if p.rate_ramp_ug_per_s != 0 or p.tones:
            t = (self._k + np.arange(n)) / self.fs_hz
            if p.rate_ramp_ug_per_s != 0:
                out += p.rate_ramp_ug_per_s * 1e-6 * t
            for tone in p.tones:
                out += tone.amplitude_ug * 1e-6 * np.sin(
                    2.0 * math.pi * tone.frequency_hz * t + tone.phase_rad
                )
        self._k += n
        return out


def generate(params: NoiseParams, n: int, fs_hz: float, rng: np.random.Generator) -> np.ndarray:
    """``n`` noise samples in g at sample rate ``fs_hz`` (Hz): ``NoiseGenerator(...).next(n)``."""
    return NoiseGenerator(params, fs_hz, rng).next(n)
