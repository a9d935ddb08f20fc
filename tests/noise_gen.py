"""Independent power-law noise generators for the Monte-Carlo tests (numpy only, never
benchctl.sim) and the exact expected overlapping AVAR of what they generate.

Each component is a linear filter h of unit white noise w (y_k = Σ_{j≤k} h_{k-j} w_j):
white FM h = δ; random-walk FM h = 1 (cumulative sum); flicker FM the Kasdin–Walter
fractional integration (1 - B)^(-1/2) (Kasdin 1995), applied by FFT convolution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def kw_filter(n: int, alpha: int) -> np.ndarray:
    """Impulse response of (1 - B)^(-alpha'/2) giving a frequency PSD ∝ f^alpha (Kasdin 1995)."""
    h = np.ones(n)
    k = np.arange(1, n)
    h[1:] = np.cumprod((k - 1 - alpha / 2.0) / k)
    return h


def convolve(h: np.ndarray, w: np.ndarray) -> np.ndarray:
    """First ``h.size`` points of the linear convolution h * w (FFT)."""
    size = 1 << math.ceil(math.log2(2 * h.size))
    return np.fft.irfft(np.fft.rfft(h, size) * np.fft.rfft(w, size), size)[: h.size]


def flicker(n: int, rng: np.random.Generator) -> np.ndarray:
    """Flicker FM with IEEE coefficient B ≈ 1 (sample units): AVAR → 2 ln 2/π."""
    return convolve(kw_filter(n, -1), rng.standard_normal(n))


def expected_avar(h: np.ndarray, ms: np.ndarray) -> np.ndarray:
    """Exact E[overlapping AVAR] (fs = 1) of y = h * w (w unit white).

    z_i = Σ_{k=i+m}^{i+2m-1} y_k - Σ_{k=i}^{i+m-1} y_k = Σ_j F(i - j) w_j with F built from the
    cumulative sums of h, so E Σ_i z_i² = Σ_u F(u)² #{i ≥ u} (O(N) per m)."""
    n = h.size
    hc = np.concatenate(([0.0], np.cumsum(h)))

    def cum(u: np.ndarray) -> np.ndarray:
        return np.where(u < 0, 0.0, hc[np.clip(u, -1, n - 1) + 1])

    out = []
    for m in ms:
        terms = n + 1 - 2 * int(m)
        u = np.arange(-2 * int(m) + 1, terms)
        f = cum(u + 2 * m - 1) - 2 * cum(u + m - 1) + cum(u - 1)
        out.append(float(np.sum(f * f * (terms - np.maximum(u, 0)))) / (2.0 * m * m * terms))
    return np.array(out)


@dataclass(frozen=True)
class Mixture:
    """White + flicker + random-walk FM with per-sample amplitudes (sample units, fs = 1):
    ``white`` σ of the white samples, ``flicker`` the Kasdin–Walter gain, ``walk`` σ of the
    random-walk increments."""

    white: float = 0.0
    flicker: float = 0.0
    walk: float = 0.0

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        y = np.zeros(n)
        if self.white:
            y += self.white * rng.standard_normal(n)
        if self.flicker:
            y += self.flicker * flicker(n, rng)
        if self.walk:
            y += self.walk * np.cumsum(rng.standard_normal(n))
        return y

    def parts(self, n: int, ms: np.ndarray) -> dict[int, np.ndarray]:
        """Exact expected AVAR of each component by its α (0 white, -1 flicker, -2 walk)."""
        delta = np.zeros(n)
        delta[0] = 1.0
        out = {}
        for alpha, amp, h in ((0, self.white, delta), (-1, self.flicker, None),
                              (-2, self.walk, np.ones(n))):
            if amp:
                out[alpha] = amp * amp * expected_avar(kw_filter(n, -1) if h is None else h, ms)
        return out

    def avar(self, n: int, ms: np.ndarray) -> np.ndarray:
        """Exact expected AVAR of the mixture at factors ``ms``."""
        return np.sum(list(self.parts(n, ms).values()), axis=0)
