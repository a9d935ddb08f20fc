"""OADEV speed against allantools, measured in the same run (one command).

    python benchmarks/bench_oadev.py [--n 10000000] [--repeat 3] [--backend auto|numba|numpy]

Data: 1e7 samples of white + random-walk acceleration noise around -1 g at 3200 Hz. Two τ
grids: octave (2^k up to N/4) and ≈100 log-spaced τ. For each, the best of ``--repeat`` runs of
``allantools.oadev(y, rate, data_type="freq", taus=…)`` and of benchctl's full ``allan()``
(phase, OADEV, noise identification, EDF and chi-square CIs) is timed: that ratio is the
headline, with the EDF/CI caches cleared before every repetition (what a fresh process pays
for a record length it has not seen; the warm figure is printed too). Also timed: the kernel
alone (phase build + OADEV, same outputs as allantools: ADEV at the same τ, ≤ 1e-9 relative),
the numpy fallback against numba, and one τ of the kernel against one read pass of the phase
array (``np.sum``), for a small m and for an m on the large-m column walk.

Targets: allan() with CIs ≥ 10× allantools on both grids; one τ ≤ 2 read passes; numpy
fallback ≤ 2× numba (the OADEV of the log100 grid). Exit status 1 when a target or the
agreement fails. Wall clock on a shared machine: run it idle (``uptime`` is printed).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable

import allantools
import numpy as np

from benchctl.analysis.allan import edf, noise_id
from benchctl.analysis.allan.core import oadev_from_phase, phase_from_samples, tau_grid
from benchctl.analysis.allan.deviation import allan
from benchctl.analysis.allan.kernel import HAVE_NUMBA, WALK_M, ssq

TARGET = 10.0  # allan() with CIs against allantools.oadev
TARGET_PASSES = 2.0  # one τ of the kernel, in read passes of the phase array
TARGET_NUMPY = 2.0  # numpy fallback against numba


def best_of(fn: Callable[[], object], repeat: int, before: Callable[[], None] | None = None
            ) -> tuple[float, object]:
    """Best wall time of ``repeat`` calls (``before`` runs untimed before each); the best CPU
    time of the process (all threads) over the same calls goes to :data:`CPU`."""
    best = cpu = float("inf")
    out: object = None
    for _ in range(repeat):
        if before is not None:
            before()
        c0, t0 = time.process_time(), time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    CPU[0] = cpu
    return best, out


CPU = [0.0]  # CPU seconds of the last best_of


def clear_caches() -> None:
    """Forget every memoised EDF/cumulant/boundary (functools caches of edf and noise_id)."""
    for mod in (edf, noise_id):
        for obj in vars(mod).values():
            if callable(getattr(obj, "cache_clear", None)):
                obj.cache_clear()


def per_tau(x: np.ndarray, backend: str, repeat: int) -> list[str]:
    """One τ of the kernel in read passes of ``x`` (np.sum: one pass, pairwise, 1 thread)."""
    t_read, _ = best_of(lambda: float(np.sum(x)), repeat + 2)
    rows = [f"one read pass of the phase (np.sum, {x.nbytes / 1e6:.0f} MB) {t_read * 1e3:6.1f} ms"]
    ok = True
    for m in (1, 1000, 4 * WALK_M):
        t, _ = best_of(lambda m=m: ssq(x, m, backend), repeat + 2)
        passes = t / t_read
        ok &= passes <= TARGET_PASSES
        row = (f"  one tau m = {m:7d}: {t * 1e3:6.1f} ms = {passes:4.2f} read passes "
               f"(target <= {TARGET_PASSES:g})")
        if backend != "numpy":
            t_np, _ = best_of(lambda m=m: ssq(x, m, "numpy"), repeat)
            row += f"; numpy {t_np * 1e3:6.1f} ms = {t_np / t:4.2f}x"
        rows.append(row)
    rows.append("  " + ("PASS" if ok else "FAIL"))
    return rows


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
    allan(y[:100_000], fs, backend=args.backend)
    warm = time.perf_counter() - t0
    backend = args.backend if args.backend != "auto" else ("numba" if HAVE_NUMBA else "numpy")
    load = os.getloadavg()[0]
    print(f"N = {args.n:.3g} samples, backend {backend}, warm-up {warm:.2f} s, "
          f"load average {load:.2f} on {os.cpu_count()} CPUs")
    grids = {
        "octave": tau_grid(args.n, "octave"),
        "log100": np.unique(np.round(np.logspace(0, np.log10(args.n // 4), 100)).astype(np.int64)),
    }
    ok = True
    for name, ms in grids.items():
        taus = ms / fs

        def kernel(ms: np.ndarray = ms, b: str = args.backend) -> np.ndarray:
            x = phase_from_samples(y, fs, backend=b)
            return np.sqrt(oadev_from_phase(x, fs, ms, b))

        def theirs(taus: np.ndarray = taus) -> np.ndarray:
            return allantools.oadev(y, rate=fs, data_type="freq", taus=taus)[1]

        t_ref, ref = best_of(theirs, args.repeat)
        c_ref = CPU[0]
        t_kernel, got = best_of(kernel, args.repeat)
        c_kernel = CPU[0]
        t_full, full = best_of(lambda ms=ms: allan(y, fs, ms=ms, backend=args.backend),
                               args.repeat, before=clear_caches)
        c_full = CPU[0]
        t_warm, _ = best_of(lambda ms=ms: allan(y, fs, ms=ms, backend=args.backend), 1)
        assert isinstance(ref, np.ndarray) and isinstance(got, np.ndarray)
        rel = float(np.max(np.abs(got / ref - 1.0)))
        rel_full = float(np.max(np.abs(full.adev_g / ref - 1.0)))  # type: ignore[attr-defined]
        ratio = t_ref / t_full
        passed = ratio >= TARGET and rel <= 1e-9 and rel_full <= 1e-9
        ok &= passed
        print(
            f"{name:7s} {ms.size:4d} taus  allantools {t_ref:7.3f} s  "
            f"allan() with CIs {t_full:7.3f} s  ratio {ratio:5.2f}x (target >= {TARGET:g})  "
            f"{'PASS' if passed else 'FAIL'}\n"
            f"        CPU s: allantools {c_ref:.3f}, allan() {c_full:.3f} "
            f"({c_ref / c_full:.2f}x), kernel {c_kernel:.3f} ({c_ref / c_kernel:.2f}x)\n"
            f"        kernel (phase + OADEV) {t_kernel:7.3f} s = {t_ref / t_kernel:5.2f}x; "
            f"noise id + EDF + CIs {t_full - t_kernel:6.3f} s cold, allan() warm "
            f"{t_warm:7.3f} s = {t_ref / t_warm:5.2f}x; max rel diff {max(rel, rel_full):.1e}"
        )
        if name == "log100" and backend == "numba":
            t_np, got_np = best_of(lambda ms=ms: kernel(ms, "numpy"), max(1, args.repeat - 1))
            assert isinstance(got_np, np.ndarray)
            rel_np = float(np.max(np.abs(got_np / ref - 1.0)))
            slower = t_np / t_kernel
            np_ok = slower <= TARGET_NUMPY and rel_np <= 1e-9
            ok &= np_ok
            print(f"        numpy fallback kernel {t_np:7.3f} s = {slower:4.2f}x numba "
                  f"(target <= {TARGET_NUMPY:g})  max rel diff {rel_np:.1e}  "
                  f"{'PASS' if np_ok else 'FAIL'}")
    rows = per_tau(phase_from_samples(y, fs, backend=args.backend), args.backend, args.repeat)
    ok &= rows[-1].strip() == "PASS"
    print("\n".join(rows))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
