"""Monte Carlo of the mismatch law and of the referred-to-sensor intervals on records from a
generator written here (not the simulator, not the law's variograms): sensor updates at f_u
(white + random walk), read at frame instants k/f_r + φ by taking the update held then
(``floor``), optionally a share of frames replaced by the previous one (repaired torn reads).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from benchctl.analysis.allan.deviation import allan
from benchctl.analysis.fit.ieee952 import fit_ieee952
from benchctl.analysis.mismatch import (
    Estimate,
    SensorNoise,
    fit_taus,
    frame_avar,
    frame_psd,
    refer_to_sensor,
)
from benchctl.analysis.spectrum.welch import welch_psd

F_U = 1000.0
N = 2e-4  # g/√Hz
K = 2e-3  # g/√s


def frames(rng: np.random.Generator, n_frames: int, f_r: float, *, k: float = 0.0,
           dup: float = 0.0) -> np.ndarray:
    """``n_frames`` frames (g) read at ``f_r`` from updates at F_U: white N (σ = N·√f_u per
    update) plus a random walk of K (steps K/√f_u); a share ``dup`` of frames (not the
    first) replaced by the frame before."""
    idx = np.floor(rng.random() + np.arange(n_frames) * (F_U / f_r)).astype(np.int64)
    n_upd = int(idx[-1]) + 1
    upd = rng.standard_normal(n_upd) * N * math.sqrt(F_U)
    if k:
        upd += np.cumsum(rng.standard_normal(n_upd)) * k / math.sqrt(F_U)
    y = upd[idx]
    if dup:
        pos = np.flatnonzero(rng.random(n_frames) < dup)
        pos = pos[pos > 0]
        y[pos] = y[pos - 1]
    return y


CASES = [(0.278, 0.0), (0.556, 0.0), (0.556, 0.02), (1.5, 0.0), (2.224, 0.0), (5.929, 0.0)]


@pytest.mark.slow
@pytest.mark.parametrize(("r", "dup"), CASES)
def test_frame_avar_and_psd_follow_the_law(r: float, dup: float) -> None:
    """Mean AVAR over 40 records of 100 000 frames at τ = 1 … 1024 frames, and the mean Welch PSD
    in five bands, each within 3.5 standard errors (of the 40-record mean; 78 checks over the
    six cases, family-wise false alarm ≈ 4 %) of the law; the law departs from the sensor's own
    AVAR by up to 3.6× here, so the check can fail."""
    f_r = r * F_U
    ms = np.array([1, 2, 4, 16, 64, 256, 1024])
    avars, psds = [], []
    psd = None
    for seed in range(40):
        y = frames(np.random.default_rng([22, seed, int(r * 1000), int(dup * 100)]), 100_000,
                   f_r, dup=dup)
        avars.append(allan(y, f_r, ms=ms).avar_g2)
        psd = welch_psd(y, f_r, nperseg=1024)
        psds.append(psd.psd_g2_hz)
    assert psd is not None
    a = np.array(avars)
    law = frame_avar(SensorNoise(N=N), ms / f_r, f_r, F_U, dup_fraction=dup)
    se = a.std(axis=0, ddof=1) / math.sqrt(len(a))
    assert np.all(np.abs(a.mean(axis=0) - law) <= 3.5 * se), ((a.mean(axis=0) / law).round(4),
                                                           (se / law).round(4))
    p = np.array(psds)
    edges = np.linspace(0.02, 0.48, 6) * f_r
    expect = frame_psd(SensorNoise(N=N), psd.freq_hz, f_r, F_U, dup_fraction=dup)
    for lo, hi in itertools.pairwise(edges):
        sel = (psd.freq_hz >= lo) & (psd.freq_hz < hi)
        band = p[:, sel].mean(axis=1)
        mean, err = band.mean(), band.std(ddof=1) / math.sqrt(len(band))
        assert abs(mean - expect[sel].mean()) <= 3.5 * err, (lo, hi, mean,
                                                                          expect[sel].mean())


def _referred_n(r: float, seed: int, f_se_rel: float) -> tuple[float, float, float, float]:
    """(referred N, its low, its high, referred K) of one white + random-walk record of 65 536
    frames, fitted like the pipeline (τ ≥ 4 update periods when reads oversample) and referred
    with an update rate measured to ``f_se_rel`` (drawn here around the truth)."""
    rng = np.random.default_rng([2222, seed, int(r * 1000)])
    f_r = r * F_U
    n = 1 << 16
    y = frames(rng, n, f_r, k=K)
    tau_min = 4.0 / F_U if r >= 2 else None
    fit = fit_ieee952(allan(y, f_r), tau_min_s=tau_min)
    est = {name: Estimate(t.value, t.low, t.high) for name, t in fit.terms.items()
           if t.supported and t.value is not None}
    f_u = F_U * (1.0 + f_se_rel * rng.standard_normal())
    ref = refer_to_sensor(est, frame_rate_hz=f_r, update_rate_hz=f_u,
                          update_rate_stderr_hz=f_se_rel * F_U, n_frames=n,
                          tau_s=fit_taus(n, f_r, tau_min_s=tau_min), read_mode="burst",
                          floor=fit.systematic_floor)
    rn, rk = ref.values["N"], ref.values.get("K")
    assert rn.value is not None and rn.low is not None and rn.high is not None
    return rn.value, rn.low, rn.high, (rk.value if rk and rk.value else math.nan)


@pytest.mark.slow
@pytest.mark.parametrize(("r", "f_se_rel"), [(0.556, 0.01), (2.224, 0.001)])
def test_referred_n_is_unbiased_and_its_interval_covers(r: float, f_se_rel: float) -> None:
    """100 records per regime (skip 0.556 with f_u known to 1 %, hold 2.224 to 0.1 %): the
    referred N is unbiased (mean within 3 s.e. and 1 % of the truth), its 68.3 % interval (fit
    interval ⊕ factor error from the update rate) does not under-cover (≥ 68.3 % − 3 binomial
    s.e.), and the referred K is unbiased (within 3 s.e. and 5 %)."""
    out = np.array([_referred_n(r, seed, f_se_rel) for seed in range(100)])
    val, lo, hi, k = out.T
    mean, se = val.mean(), val.std(ddof=1) / math.sqrt(len(val))
    assert abs(mean - N) <= 3 * se and abs(mean / N - 1) < 0.01, (mean / N, se / N)
    cover = float(np.mean((lo <= N) & (hi >= N)))
    assert cover >= 0.683 - 3 * math.sqrt(0.683 * 0.317 / len(val)), cover
    k = k[np.isfinite(k)]
    k_se = k.std(ddof=1) / math.sqrt(k.size)
    assert k.size >= 95 and abs(k.mean() - K) <= max(3 * k_se, 0.0) and abs(k.mean() / K - 1) < 0.05
