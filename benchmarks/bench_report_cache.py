"""Benchmark: the demo report (`make demo`'s 11 runs x 20 s) without cache, cold and warm.

One command::

    python benchmarks/bench_report_cache.py

It runs campaigns/baud_sweep.yaml on the simulated bench once (kept under benchmarks/out/,
gitignored), then times ``benchctl report`` of it in fresh processes: ``--no-cache`` (the
baseline: every run analysed, nothing stored), cold (cache emptied first: every run analysed
and stored), warm (nothing changed: the report is current, its files re-used) and warm with
the stored report removed (every run taken from the run cache, the files drawn and written
again: the warm path before the report-level cache). It prints the wall times, the ratios
against the baseline measured in the same run and against the issue's targets (warm ≤ 1 s,
a report ≤ 5 s), whether the warm report left every file byte-identical and untouched,
whether the rewritten one's report.json (but its ``generated_utc`` and the SHA-256 of the
two files that state it) and summary.csv are byte-identical to the cold ones, and (one
more, untimed warm report under ``python -X importtime``) whether the warm report imported
scipy or matplotlib.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
OUT = HERE / "out" / "demo"
CAMPAIGN = REPO / "campaigns" / "baud_sweep.yaml"
TARGET_WARM_S = 1.0
TARGET_REPORT_S = 5.0


def benchctl(*args: str) -> list[str]:
    return [sys.executable, "-m", "benchctl", *args]


def ensure_demo() -> Path:
    """The demo campaign's run directory (captured once on the simulated bench)."""
    latest = OUT / "baud_sweep" / "latest"
    if not (latest / "summary.json").exists():
        shutil.rmtree(OUT, ignore_errors=True)
        print("capturing the demo campaign on sim:// …", flush=True)
        subprocess.run(benchctl("run", str(CAMPAIGN), "--out", str(OUT)), check=True,
                       capture_output=True, cwd=REPO)
    return latest.resolve()


def timed_report(run_dir: Path, jobs: int, *extra: str) -> float:
    """Wall time (s) of one ``benchctl report`` in a fresh process."""
    t0 = time.perf_counter()
    p = subprocess.run(benchctl("report", str(run_dir), "--jobs", str(jobs), *extra),
                       capture_output=True, text=True, cwd=REPO)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"benchctl report failed (exit {p.returncode}): {p.stderr[-2000:]}")
    return wall


def outputs(run_dir: Path) -> tuple[list[str], bytes]:
    """report.json without its generated_utc line and the SHA-256 of the two files that
    state that time too (curves.h5, report.html), and summary.csv."""
    lines = (run_dir / "report.json").read_text(encoding="utf-8").splitlines()
    skip = ('"generated_utc"', '"curves.h5": "', '"report.html": "')
    return ([x for x in lines if not x.strip().startswith(skip)],
            (run_dir / "summary.csv").read_bytes())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                    help="--jobs passed to benchctl report (default: CPUs)")
    args = ap.parse_args()
    run_dir = ensure_demo()
    load = os.getloadavg()[0]
    base = timed_report(run_dir, args.jobs, "--no-cache")
    shutil.rmtree(run_dir / ".cache", ignore_errors=True)
    cold = timed_report(run_dir, args.jobs)
    cold_out = outputs(run_dir)
    files = ("curves.h5", "report.html", "report.json", "summary.csv")
    before = {n: ((run_dir / n).read_bytes(), (run_dir / n).stat().st_mtime_ns) for n in files}
    warm = timed_report(run_dir, args.jobs)
    kept = before == {n: ((run_dir / n).read_bytes(), (run_dir / n).stat().st_mtime_ns)
                      for n in files}
    imports = subprocess.run([sys.executable, "-X", "importtime", "-m", "benchctl", "report",
                              str(run_dir), "--jobs", str(args.jobs)], capture_output=True,
                             text=True, cwd=REPO)
    loaded = {line.rsplit("|", 1)[-1].strip().split(".")[0]
              for line in imports.stderr.splitlines() if line.startswith("import time:")}
    heavy = sorted(loaded & {"scipy", "matplotlib"})
    size = sum(p.stat().st_size for p in (run_dir / ".cache").glob("*.npz"))
    for p in (run_dir / ".cache").glob("report.*.npz"):
        p.unlink()  # the stored report: without it, the run results are re-used, files redrawn
    rewrite = timed_report(run_dir, args.jobs)
    same = outputs(run_dir) == cold_out
    print(f"load average before: {load:.1f} on {os.cpu_count()} CPUs; --jobs {args.jobs}")
    print(f"demo report --no-cache (baseline): {base:6.2f} s")
    print(f"demo report cold (stores):         {cold:6.2f} s  = {cold / base:.2f} x baseline"
          f"  (target {TARGET_REPORT_S:g} s: {cold / TARGET_REPORT_S:.2f},"
          f" {'OK' if cold <= TARGET_REPORT_S else 'OVER'})")
    print(f"demo report warm (reuses):         {warm:6.2f} s  = {warm / cold:.3f} x cold"
          f" = {warm / base:.3f} x baseline  (target {TARGET_WARM_S:g} s:"
          f" {warm / TARGET_WARM_S:.2f}, {'OK' if warm <= TARGET_WARM_S else 'OVER'})")
    print(f"  warm files {'byte-identical and untouched' if kept else 'CHANGED'}; scipy/"
          f"matplotlib imported: {', '.join(heavy) if heavy else 'neither'}")
    print(f"demo report runs reused, files rewritten: {rewrite:6.2f} s  = {rewrite / cold:.3f} x"
          f" cold; warm = {warm / rewrite:.3f} x this (the warm path before the report cache)")
    print(f"cache: {size / 1e6:.1f} MB for 11 runs; rewritten report.json (but generated_utc"
          " and the hashes of the two files stating it) "
          f"and summary.csv {'identical to' if same else 'DIFFER from'} the cold ones")


if __name__ == "__main__":
    main()
