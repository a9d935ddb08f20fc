"""Benchmark: `benchctl report` of one 12-hour 3200 Hz run (~138 M samples).

One command::

    python benchmarks/bench_report.py            # full target: 12 h (and a 1 h baseline)
    python benchmarks/bench_report.py --hours 2  # smaller target, same 1 h baseline

It writes the run files itself (synthetic frames at the paper bench's 3200 Hz / 105 kbaud
rates through the real store writer; cached under benchmarks/out/, gitignored), then runs
``benchctl report --no-cache`` on each in a fresh subprocess (every run analysed; the cached
report is benchmarks/bench_report_cache.py's), measuring wall time and the child's peak RSS
(``resource.getrusage(RUSAGE_CHILDREN).ru_maxrss`` of a one-child wrapper process). It prints
the figures, the ratios against the targets (60 s, 4 GB) and the scaling of time and memory
from the 1-hour baseline measured in the same run (linear scaling: ratio ≈ hours ratio).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
OUT = HERE / "out"
SAMPLES_PER_S = 3200
TORN_FRACTION = 0.013
TARGET_S = 60.0
TARGET_RSS_GB = 4.0

_CHILD = r"""
import json, resource, subprocess, sys, time
t0 = time.perf_counter()
p = subprocess.run(sys.argv[1:], capture_output=True, text=True)
wall = time.perf_counter() - t0
ru = resource.getrusage(resource.RUSAGE_CHILDREN)
print(json.dumps({"rc": p.returncode, "wall_s": wall, "rss_kb": ru.ru_maxrss,
                  "cpu_s": ru.ru_utime + ru.ru_stime,
                  "stderr": p.stderr[-2000:], "stdout": p.stdout[-3000:]}))
"""


def ensure_run(hours: float) -> Path:
    """Results dir with one run of ``hours`` at 3200 Hz (generated once, then cached)."""
    sys.path.insert(0, str(REPO / "tests"))
    from test_report_fixtures import make_results_dir

    # 3200 samples per second of record (the ODR), so 12 h = 138.24 M samples; at the bench's
    # ~3153 Hz frame rate that is a 12.2 h capture (slightly more work than 12 h of frames).
    n_frames = round(hours * 3600 * SAMPLES_PER_S)
    root = OUT / f"report_{hours:g}h"
    marker = root / "done.json"
    key = {"n_frames": n_frames, "torn_fraction": TORN_FRACTION}
    if marker.exists() and json.loads(marker.read_text()) == key:
        return root
    import shutil

    shutil.rmtree(root, ignore_errors=True)
    t0 = time.perf_counter()
    print(f"generating {hours:g} h run ({n_frames / 1e6:.1f} M frames) …", flush=True)
    # torn reads at the rate the simulated paper bench shows (~1.3 % of updates), so the
    # torn-event spectrum (beat measurement) is part of the measured work
    make_results_dir(root, [{"n_frames": n_frames, "odr_hz": 3200.0, "baud": 105000,
                             "torn_fraction": TORN_FRACTION}], campaign="bench")
    marker.write_text(json.dumps(key))
    print(f"  generated in {time.perf_counter() - t0:.0f} s", flush=True)
    return root


def measure(root: Path, jobs: int) -> dict[str, float]:
    """Run ``benchctl report`` on ``root`` in a subprocess; wall time and peak RSS."""
    results = root / "bench"  # campaign folder; report picks its latest run dir
    cmd = [sys.executable, "-c", _CHILD, sys.executable, "-m", "benchctl", "report",
           str(results), "--jobs", str(jobs), "--no-cache"]  # the analysis, not the cache
    out = subprocess.run(cmd, capture_output=True, text=True, check=True)
    res = json.loads(out.stdout)
    if res["rc"] != 0:
        raise SystemExit(f"benchctl report failed (exit {res['rc']}): {res['stderr']}")
    return {"wall_s": res["wall_s"], "rss_gb": res["rss_kb"] / 1024**2, "cpu_s": res["cpu_s"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=12.0, help="length of the target run, h")
    ap.add_argument("--baseline-hours", type=float, default=1.0, help="baseline run length, h")
    ap.add_argument("--jobs", type=int, default=2, help="--jobs passed to benchctl report")
    args = ap.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    base_dir = ensure_run(args.baseline_hours)
    big_dir = ensure_run(args.hours)
    base = measure(base_dir, args.jobs)
    big = measure(big_dir, args.jobs)
    n_big = args.hours * 3600 * SAMPLES_PER_S
    k = args.hours / args.baseline_hours
    print(f"load average before: {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs "
          "(wall times include other processes' load; CPU time does not)")
    print(f"baseline {args.baseline_hours:g} h: {base['wall_s']:.1f} s wall, {base['cpu_s']:.1f} s "
          f"CPU, peak RSS {base['rss_gb']:.2f} GB")
    print(f"target   {args.hours:g} h ({n_big / 1e6:.0f} M samples): {big['wall_s']:.1f} s wall, "
          f"{big['cpu_s']:.1f} s CPU, peak RSS {big['rss_gb']:.2f} GB")
    print(f"time / target {TARGET_S:g} s          = {big['wall_s'] / TARGET_S:.2f}"
          f"  ({'OK' if big['wall_s'] <= TARGET_S else 'OVER'})")
    print(f"peak RSS / target {TARGET_RSS_GB:g} GB     = {big['rss_gb'] / TARGET_RSS_GB:.2f}"
          f"  ({'OK' if big['rss_gb'] <= TARGET_RSS_GB else 'OVER'})")
    print(f"time ratio {args.hours:g} h / {args.baseline_hours:g} h = "
          f"{big['wall_s'] / base['wall_s']:.2f}  (linear: {k:.2f})")
    print(f"RSS ratio  {args.hours:g} h / {args.baseline_hours:g} h = "
          f"{big['rss_gb'] / base['rss_gb']:.2f}  (linear or better: <= {k:.2f})")


if __name__ == "__main__":
    main()
