"""Monte-Carlo acceptance of the IEEE 952 fit and of the simultaneous limits it uses (the
Allan intervals' coverage: tests/test_allan_coverage.py).

Every record is generated here with numpy (white: normal; random walk: cumsum; flicker FM:
Kasdin–Walter fractional integration (1 - B)^(-1/2) by FFT convolution, tests/noise_gen.py),
never with benchctl.sim, and every expected value is computed from the generator itself. Seeds are
fixed (results reproducible) and differ from the seeds used to calibrate the fit's thresholds
(docs/analysis/fit.md). Tolerances are statistical: binomial standard errors are stated at each
assertion.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from benchctl.analysis.allan.deviation import AllanResult, allan
from benchctl.analysis.fit.ieee952 import fit_ieee952
from benchctl.analysis.fit.model import SYSTEMATIC_FLOOR, Ieee952Fit, term_basis
from tests.noise_gen import Mixture, flicker

pytestmark = pytest.mark.slow

# ---------------------------------------------------------------------------------------------
# IEEE 952 fit: calibration of "supported", envelope, recovery

FS_FP = 1.0  # Hz: 3 h = 10 800 samples (octave m ≤ 2048), 12 h = 43 200 (m ≤ 8192)
N_TRUE = 100e-6  # g/√Hz
K_TRUE = 5e-6  # g/√s
FP_SEEDS = 100


def _record(hours: float, fs: float, rng: np.random.Generator, *, n_g: float = N_TRUE,
            b_g: float = 0.0, k_g: float = 0.0) -> np.ndarray:
    """White (N g/√Hz) + flicker FM (B g) + random walk (K g/√s) samples in g at ``fs``."""
    n = int(hours * 3600 * fs)
    y = n_g * math.sqrt(fs) * rng.standard_normal(n)
    if b_g:
        y += b_g * flicker(n, rng)
    if k_g:
        y += k_g / math.sqrt(fs) * np.cumsum(rng.standard_normal(n))
    return y


def _envelope_ok(fit: Ieee952Fit, av: AllanResult) -> bool:
    """No supported term alone above any used point's upper limit (simultaneous 99 %, with
    the fit's systematic floor), recomputed here from the AllanResult."""
    used = np.isin(av.tau_s, fit.excluded_tau_s, invert=True)
    nu = 1.0 / (1.0 / av.edf[used] + fit.systematic_floor**2 / 2.0)
    hi = av.avar_g2[used] * nu / chi2.ppf(0.01 / used.sum(), nu)
    for name, t in fit.terms.items():
        curve = (t.value or 0.0) ** 2 * term_basis(name, av.tau_s[used])
        if t.supported and np.any(curve > hi * (1 + 1e-9)):
            return False
    return True


@pytest.mark.parametrize("hours", [3, 12])
@pytest.mark.parametrize("with_rw", [False, True], ids=["white", "white+rw"])
def test_supported_false_positive_rate(hours: int, with_rw: bool) -> None:
    """B, K (when absent), R and Q are 'supported' in ≤ 5 % of 100 records.

    Measured rate p̂ of 100: binomial SE ≤ √(.05·.95/100) = 2.2 %; the thresholds were
    calibrated on other seeds to ≈ 2 % (seeds 1000·h + 0…99), so ≤ 5 of 100 is required."""
    counts = {"Q": 0, "B": 0, "K": 0, "R": 0}
    envelope_failures = 0
    k_inside = 0
    for seed in range(FP_SEEDS):
        rng = np.random.default_rng(90_000 + 1000 * hours + seed + (500 if with_rw else 0))
        av = allan(_record(hours, FS_FP, rng, k_g=K_TRUE if with_rw else 0.0), FS_FP)
        fit = fit_ieee952(av)
        assert fit.terms["N"].supported
        for name in counts:
            counts[name] += int(fit.terms[name].supported)
        envelope_failures += int(not _envelope_ok(fit, av))
        k = fit.terms["K"]
        if with_rw and k.supported and k.low is not None and k.high is not None:
            k_inside += int(k.low <= K_TRUE <= k.high)
    if with_rw:
        assert counts.pop("K") >= 99  # the random walk itself is found
        # 1σ intervals of K: nominal 68 %; 100 records → SE 4.7 %, ±15 % = 3.2 SE
        assert abs(k_inside / FP_SEEDS - 0.683) <= 0.15, k_inside
    for name, c in counts.items():
        assert c <= 5, (name, counts)
    assert envelope_failures == 0


RECOVERY_FS = 10.0  # Hz, 12 h = 432 000 samples
RECOVERY_SEEDS = 12


@pytest.mark.parametrize(
    ("b_g", "k_g"),
    [(20e-6, 0.0), (50e-6, 0.0), (0.0, K_TRUE), (20e-6, K_TRUE)],
    ids=["B20", "B50", "K5", "B20+K5"],
)
def test_recovery_independent_generator(b_g: float, k_g: float) -> None:
    """12 h at 10 Hz, N = 100 µg/√Hz: every record gives N within 2 %, B within 15 %,
    K within 20 % (all present terms supported)."""
    for seed in range(RECOVERY_SEEDS):
        rng = np.random.default_rng(70_000 + seed + int(1e6 * b_g) + int(1e7 * k_g))
        fit = fit_ieee952(allan(_record(12, RECOVERY_FS, rng, b_g=b_g, k_g=k_g), RECOVERY_FS))
        t = fit.terms
        assert t["N"].value == pytest.approx(N_TRUE, rel=0.02), seed
        for name, true in (("B", b_g), ("K", k_g)):
            if true:
                assert t[name].supported, (seed, name)
                assert t[name].value == pytest.approx(true, rel=0.15 if name == "B" else 0.20)
        assert fit.model_adequate and not fit.warnings


ENVELOPE_RECORDS = 400  # binomial SE of a 1 % rate: 0.5 %


@pytest.mark.parametrize("case", ["white", "white+walk", "white+flicker+walk"])
def test_true_model_under_simultaneous_99_upper_limit(case: str) -> None:
    """Acceptance (b) restated: the data's simultaneous 99 % upper limit (one-sided, Šidák
    over every τ of the octave grid, chi-square on each point's EDF with the stated 2 %
    floor) lies below the generator's exact AVAR — and so below some true term — in ≤ 2 % of
    400 records (nominal 1 %, SE 0.5 %). The fit's envelope is this limit."""
    mix = {"white": Mixture(white=1.0), "white+walk": Mixture(white=1.0, walk=0.01),
           "white+flicker+walk": Mixture(white=1.0, flicker=0.1, walk=0.005)}[case]
    rng = np.random.default_rng(19_000 + len(case))
    n = 8192
    exceeded = 0
    truth = None
    for _ in range(ENVELOPE_RECORDS):
        av = allan(mix.sample(n, rng), 1.0)
        if truth is None:
            truth = mix.avar(n, av.m)
        _, hi = av.band_g(0.99, floor=SYSTEMATIC_FLOOR, upper_only=True)
        exceeded += int(np.any(np.sqrt(truth) > hi))
    assert exceeded <= 0.02 * ENVELOPE_RECORDS, exceeded
