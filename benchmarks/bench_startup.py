"""CLI start-up: ``benchctl --help``, ``validate``, ``plan``, ``ls`` and ``import benchctl`` against
baselines measured in the same run (one command).

    python benchmarks/bench_startup.py [--repeat 7]

Each row is a fresh ``python …`` process, timed from spawn to exit (best of ``--repeat``; wall
clock and the child's CPU time from ``RUSAGE_CHILDREN``). Baselines: ``python -c pass`` (the
interpreter), ``python -c "import numpy"`` (what any analysis needs) and the old start-up,
every command module imported (``benchctl.cli`` with all of :data:`benchctl.cli.COMMANDS`
registered, as ``--help`` did before commands were imported on use); ``import xarray, pandas``
shows what ``import benchctl`` avoids by resolving its API names on use. The commands run on
campaigns/baud_sweep.yaml (validate, plan) and on a small results directory written here (ls).
Prints the absolute figures, their ratios to the baselines and the target (≤ 0.3 s wall on
this 2-core machine, idle) per command; exit status 1 when a target fails.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
TARGET_S = 0.3


def timed(argv: list[str], repeat: int, env: dict[str, str]) -> tuple[float, float]:
    """Best wall and best CPU seconds (user + sys) of ``argv`` over ``repeat`` fresh runs."""
    walls, cpus = [], []
    for _ in range(repeat):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.run(argv, cwd=REPO, env=env, capture_output=True, text=True)
        walls.append(time.perf_counter() - t0)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
        if proc.returncode != 0:
            raise SystemExit(f"{' '.join(argv)} failed ({proc.returncode}):\n{proc.stderr}")
    return min(walls), min(cpus)


def results_dir(root: Path) -> Path:
    """A results root with one campaign run directory of two small run files."""
    sys.path.insert(0, str(REPO / "tests"))
    from test_report_fixtures import make_results_dir

    make_results_dir(root, [{"n_frames": 500}, {"n_frames": 500, "seed": 1}])
    return root


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    py = sys.executable
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    eager = ("import benchctl.cli as c\n"
             "for n in c.COMMANDS: c._command_info(n)\n")
    with tempfile.TemporaryDirectory() as tmp:
        res = results_dir(Path(tmp))
        rows: list[tuple[str, list[str], bool]] = [
            ("python -c pass", [py, "-c", "pass"], False),
            ("python -c 'import numpy'", [py, "-c", "import numpy"], False),
            ("every command imported (old)", [py, "-c", eager], False),
            ("import xarray, pandas", [py, "-c", "import xarray, pandas"], False),
            ("import benchctl", [py, "-c", "import benchctl"], True),
            ("benchctl --help", [py, "-m", "benchctl", "--help"], True),
            ("benchctl validate", [py, "-m", "benchctl", "validate",
                                   "campaigns/baud_sweep.yaml"], True),
            ("benchctl plan", [py, "-m", "benchctl", "plan", "campaigns/baud_sweep.yaml"], True),
            ("benchctl ls", [py, "-m", "benchctl", "ls", str(res)], True),
        ]
        timed([py, "-m", "benchctl", "--help"], 1, env)  # byte-compile once
        figures = {label: timed(argv, args.repeat, env) for label, argv, _ in rows}
    base, numpy_t = figures["python -c pass"][0], figures["python -c 'import numpy'"][0]
    print(f"best of {args.repeat}, load average {os.getloadavg()[0]:.2f} on "
          f"{os.cpu_count()} CPUs")
    print(f"{'':30s} {'wall s':>7s} {'cpu s':>7s} {'/ pass':>7s} {'/ numpy':>8s}  target")
    ok = True
    for label, _, checked in rows:
        wall, cpu = figures[label]
        verdict = ""
        if checked:
            good = wall <= TARGET_S
            ok &= good
            verdict = f"<= {TARGET_S:g} s {'PASS' if good else 'FAIL'}"
        print(f"{label:30s} {wall:7.3f} {cpu:7.3f} {wall / base:6.1f}x {wall / numpy_t:7.2f}x"
              f"  {verdict}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
