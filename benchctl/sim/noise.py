"""Noise terms of the simulated sensor (pure numpy, seeded by the caller's Generator).

All amplitudes are in physical units per axis; ``generate`` returns acceleration in g at the
sensor's *update* instants (one value per update, sample rate ``fs_hz`` = true update rate).

Interface contract (used by :mod:`benchctl.sim.sensor`): ``NoiseParams`` is a pydantic model
parsed from the bench config's ``simulator.noise.<axis>`` section; ``generate(params, n, fs_hz,
rng)`` returns an ``(n,)`` float64 array in g. More terms are added here, never in the sensor.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


class NoiseParams(BaseModel):
    """Noise of one axis. Densities are one-sided."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    white_ug_rthz: float = Field(
        0.0, ge=0, description="white noise density N, µg/√Hz (band-limited to fs/2)"
    )


def generate(params: NoiseParams, n: int, fs_hz: float, rng: np.random.Generator) -> np.ndarray:
    """``n`` noise samples in g at sample rate ``fs_hz`` (Hz)."""
    out = np.zeros(n)
    if params.white_ug_rthz > 0:
        sigma_g = params.white_ug_rthz * 1e-6 * np.sqrt(fs_hz / 2.0)
        out += rng.standard_normal(n) * sigma_g
    return out
