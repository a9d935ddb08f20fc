"""OADEV speed against allantools, measured in the same run (one command).

    python benchmarks/bench_oadev.py [--n 10000000] [--repeat 3] [--backend auto|numba|numpy]

Data: 1e7 samples of white + random-walk acceleration noise around -1 g at 3200 Hz. Two τ
grids: octave (2^k up to N/4) and ≈100 log-spaced τ. For each, the best of ``--repeat`` runs of
``allantools.oadev(y, rate, data_type="freq", taus=…)`` and of benchctl's OADEV (phase build +
kernel, same outputs: τ, ADEV, n) are timed; the numbers must agree to ≤ 1e-9 relative.
benchctl's full ``allan()`` (adds noise identification, EDF and chi-square CIs) is timed too.
Target: ratio ≥ 5 on both grids. Exit status 1 when a target or the agreement fails.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable

import allantools
import numpy as np

from benchctl.analysis.allan.core import oadev_from_phase, phase_from_samples, tau_grid
from benchctl.analysis.allan.deviation import allan
from benchctl.analysis.allan.kernel import HAVE_NUMBA, ssq

TARGET = 5.0


def best_of(fn: Callable[[], object], repeat: int) -> tuple[float, object]:
    best = float("inf")
    out: object = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10_000_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--backend", default="auto", choices=["auto", "numba", "numpy"])
    args = ap.parse_args()
    fs = 3200.0
    rng = np.random.default_rng(0)
    y = -1.0 + 3e-3 * rng.standard_normal(args.n) + 1e-7 * np.cumsum(rng.standard_normal(args.n))
    t0 = time.perf_counter()
    ssq(np.zeros(16), 1, args.backend)  # JIT compile / load the cached kernel
    warm = time.perf_counter() - t0
    backend = args.backend if args.backend != "auto" else ("numba" if HAVE_NUMBA else "numpy")
    print(f"N = {args.n:.3g} samples, backend {backend}, kernel warm-up {warm:.2f} s")
    grids = {
        "octave": tau_grid(args.n, "octave"),
        "log100": np.unique(np.round(np.logspace(0, np.log10(args.n // 4), 100)).astype(np.int64)),
    }
    ok = True
    for name, ms in grids.items():
        taus = ms / fs

        def ours(ms: np.ndarray = ms) -> np.ndarray:
            x = phase_from_samples(y, fs, backend=args.backend)
            return np.sqrt(oadev_from_phase(x, fs, ms, args.backend))

        def theirs(taus: np.ndarray = taus) -> np.ndarray:
            return allantools.oadev(y, rate=fs, data_type="freq", taus=taus)[1]

        t_ref, ref = best_of(theirs, args.repeat)
        t_ours, got = best_of(ours, args.repeat)
        t_full, full = best_of(
            lambda ms=ms: allan(y, fs, ms=ms, backend=args.backend), max(1, args.repeat - 1)
        )
        assert isinstance(ref, np.ndarray) and isinstance(got, np.ndarray)
        rel = float(np.max(np.abs(got / ref - 1.0)))
        rel_full = float(np.max(np.abs(full.adev_g / ref - 1.0)))  # type: ignore[attr-defined]
        ratio = t_ref / t_ours
        passed = ratio >= TARGET and rel <= 1e-9 and rel_full <= 1e-9
        ok &= passed
        print(
            f"{name:7s} {ms.size:4d} taus  allantools {t_ref:7.3f} s  benchctl {t_ours:7.3f} s  "
            f"ratio {ratio:5.2f}x  (allan() with CIs {t_full:7.3f} s, {t_ref / t_full:5.2f}x)  "
            f"max rel diff {max(rel, rel_full):.1e}  {'PASS' if passed else 'FAIL'}"
        )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
