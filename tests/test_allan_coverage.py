"""Monte-Carlo acceptance of the Allan intervals and noise labels on single noise types and on
mixtures (issue 19, finding 6), with the generators of tests/noise_gen.py (numpy, not
benchctl.sim) and the exact expected AVAR of each generator. Seeds fixed; binomial standard
errors stated at each assertion."""

from __future__ import annotations

import numpy as np
import pytest

from benchctl.analysis.allan.deviation import allan
from tests.noise_gen import Mixture

pytestmark = pytest.mark.slow

N_SAMPLES = 8192  # octave grid m = 1 … 2048 (12 τ)
RECORDS = 1500  # per case; binomial SE at 68.3 %: √(.683·.317/1500) = 1.20 %
CASES = {
    "white": Mixture(white=1.0),
    "flicker": Mixture(flicker=1.0),
    "walk": Mixture(walk=1.0),
    # white = walk at m ≈ 170
    "white+walk": Mixture(white=1.0, walk=0.01),
    # white = flicker at m ≈ 230, flicker = walk at m ≈ 530
    "white+flicker+walk": Mixture(white=1.0, flicker=0.1, walk=0.005),
}


def _run(
    mix: Mixture, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[int, np.ndarray]]:
    """(m, coverage per τ, α labels (records × τ), true AVAR parts by α)."""
    rng = np.random.default_rng(seed)
    inside: np.ndarray | None = None
    labels = []
    ms = truth = None
    parts: dict[int, np.ndarray] = {}
    for _ in range(RECORDS):
        r = allan(mix.sample(N_SAMPLES, rng), 1.0)
        if inside is None:
            ms = r.m
            parts = mix.parts(N_SAMPLES, ms)
            truth = mix.avar(N_SAMPLES, ms)
            inside = np.zeros(ms.size)
        inside += (r.ci_low_g**2 <= truth) & (truth <= r.ci_high_g**2)
        labels.append(r.alpha)
    assert inside is not None and ms is not None
    return ms, inside / RECORDS, np.array(labels), parts


@pytest.mark.parametrize(("case", "seed"), [(c, 1900 + k) for k, c in enumerate(CASES)])
def test_coverage_at_every_tau(case: str, seed: int) -> None:
    """68.3 % intervals cover the generator's exact AVAR 68.3 % ± 4 % at every τ (m = 1 … N/4)
    on single types and mixtures. 1500 records: SE 1.2 %, ±4 % = 3.3 SE (60 τ×case checks).

    Where one component carries ≥ 95 % of the true AVAR and ≥ 32 non-overlapping averages
    exist (m ≤ N/32), the α label names it in ≥ 95 % of records (the lag-1 label of the former
    code called white-dominated τ of white + walk records flicker)."""
    ms, cov, labels, parts = _run(CASES[case], seed)
    table = dict(zip(ms.tolist(), cov.round(3), strict=True))
    assert np.all(np.abs(cov - 0.683) <= 0.04), table
    total = np.sum(list(parts.values()), axis=0)
    for alpha, part in parts.items():
        dominant = (part >= 0.95 * total) & (ms <= N_SAMPLES // 32)
        right = np.mean(labels[:, dominant] == alpha, axis=0)
        assert np.all(right >= 0.95), (alpha, ms[dominant], right)


def test_white_dominated_tau_of_white_plus_walk_is_white() -> None:
    """Finding 6: white + random walk at 100 Hz (white σ 1 per sample, walk 5e-4 per sample:
    white carries 99.9 % of the AVAR at 1.28 s, ≥ 97 % up to 5.12 s). The former lag-1 label
    called 2.56 and 5.12 s flicker in 20 and 78 of these 200 records (98 of 2000 record × τ);
    the label from the fitted composition must be white there in ≥ 98 % (measured: all)."""
    rng = np.random.default_rng(1919)
    n, fs = 1 << 16, 100.0
    mix = Mixture(white=1.0, walk=5e-4)
    wrong = checked = 0
    white = None
    for _ in range(200):
        r = allan(mix.sample(n, rng), fs)
        if white is None:
            parts = mix.parts(n, r.m)
            white = parts[0] >= 0.97 * (parts[0] + parts[-2])
        wrong += int(np.sum(r.alpha[white] != 0))
        checked += int(white.sum())
    assert checked >= 200 * 9
    assert wrong <= 0.02 * checked, (wrong, checked)


MIN_RECORDS = 400  # binomial SE of a 15.9 % tail: 1.8 %


@pytest.mark.parametrize("case", ["white", "white+walk", "flicker"])
def test_adev_minimum_interval_covers_the_true_minimum(case: str) -> None:
    """The interval of ``AllanResult.minimum`` (nominal 68.3 %, each tail ≤ 15.9 % by
    construction) misses the smallest true ADEV of the grid below or above in ≤ 15.9 % + 3 SE
    of 400 records each (measured, interval wholly above / below: white 15.5 % / 0 %, the
    minimum at the longest τ in 92 % of records; white + walk 7.5 % / 2.3 %; flicker 0.3 % /
    3.8 %)."""
    mix = CASES[case]
    rng = np.random.default_rng(1990)
    below = above = 0
    truth = None
    for _ in range(MIN_RECORDS):
        r = allan(mix.sample(N_SAMPLES, rng), 1.0)
        if truth is None:
            truth = float(np.sqrt(mix.avar(N_SAMPLES, r.m).min()))
        mn = r.minimum
        assert mn is not None and mn.low_g <= mn.adev_g <= mn.high_g
        below += int(mn.high_g < truth)
        above += int(mn.low_g > truth)
    limit = 0.1585 + 3 * 0.018
    assert above / MIN_RECORDS <= limit and below / MIN_RECORDS <= limit, (above, below)
    assert 1 - (above + below) / MIN_RECORDS >= 0.683 - 3 * 0.023
