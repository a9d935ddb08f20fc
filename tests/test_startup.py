"""Start-up: ``benchctl --help``, ``validate``, ``plan`` and ``ls`` import neither scipy nor
matplotlib nor numba nor xarray/pandas (a check of imports in a fresh ``python -X importtime -m
benchctl``, not a timing: benchmarks/bench_startup.py times them), and the lazily assembled CLI
prints the same help as the one with every command imported."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from test_report_fixtures import make_results_dir

import benchctl

ROOT = Path(benchctl.__file__).resolve().parents[1]
HEAVY = ("scipy", "matplotlib", "numba", "llvmlite", "xarray", "pandas", "h5netcdf")


def _run(args: list[str], *, columns: int = 80) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, COLUMNS=str(columns), PYTHONPATH=str(ROOT))
    env.pop("PYTHONIOENCODING", None)
    return subprocess.run([sys.executable, *args], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=300)


def _imported(stderr: str) -> set[str]:
    """Module names from ``-X importtime`` lines (``import time: self | cumulative | name``)."""
    out = set()
    for line in stderr.splitlines():
        if line.startswith("import time:") and line.count("|") == 2:
            out.add(line.rsplit("|", 1)[1].strip())
    return out


def _heavy(mods: set[str]) -> list[str]:
    return sorted(m for m in mods if m.split(".")[0] in HEAVY)


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("startup")
    make_results_dir(root, [{"n_frames": 500}, {"n_frames": 500, "seed": 1}])
    return root


@pytest.mark.parametrize("args", [
    ["--help"],
    ["validate", "campaigns/baud_sweep.yaml", "campaigns/filters.yaml",
     "campaigns/mechanism.yaml"],
    ["plan", "campaigns/baud_sweep.yaml"],
    ["plan", "campaigns/filters.yaml", "--json"],
    ["ls", "{results}"],
], ids=["help", "validate", "plan", "plan-filters", "ls"])
def test_light_commands_import_no_heavy_module(args: list[str], results: Path) -> None:
    argv = [a.replace("{results}", str(results)) for a in args]
    proc = _run(["-X", "importtime", "-m", "benchctl", *argv])
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip(), "the command printed nothing"
    mods = _imported(proc.stderr)
    assert "benchctl.cli" in mods
    assert not _heavy(mods), _heavy(mods)
    if args[0] == "ls":
        assert "synthetic  (1 run directories" in proc.stdout


def test_import_benchctl_is_light_and_its_api_resolves_on_use() -> None:
    """``import benchctl`` imports no API module, xarray or pandas; the names of docs/api.md
    resolve on first use, to the analysis library's functions for the re-exported ones."""
    code = ("import sys\n"
            "import benchctl\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in {'xarray', 'pandas'}"
            " or m.startswith('benchctl.')))\n"
            "import benchctl.analysis as a\n"
            "print(benchctl.analyze_samples is a.analyze_samples, benchctl.analyze_run is "
            "a.analyze_run, callable(benchctl.open_run), callable(benchctl.open_report), "
            "callable(benchctl.open_curves))\n"
            "print(set(benchctl.__all__) <= set(dir(benchctl)))\n"
            "try:\n    benchctl.nothing\nexcept AttributeError as e:\n    print(e)\n")
    proc = _run(["-X", "importtime", "-c", code])
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.splitlines() == ["[]", "True True True True True", "True",
                                        "module 'benchctl' has no attribute 'nothing'"]
    assert "benchctl.api.files" in _imported(proc.stderr)  # resolved on use


def test_the_import_check_sees_heavy_modules() -> None:
    """Control: the same parsing finds scipy and numba when they are imported (an analysis
    command's module chain), so the test above can fail."""
    proc = _run(["-X", "importtime", "-c", "import benchctl.analysis.filters.response"])
    assert proc.returncode == 0, proc.stderr[-2000:]
    heavy = {m.split(".")[0] for m in _heavy(_imported(proc.stderr))}
    assert {"scipy", "numba"} <= heavy


def test_settings_and_filter_specs_import_light() -> None:
    """The settings read the filter specs; ``filters/__init__`` no longer imports the filters
    (scipy, numba, PyWavelets) with them; its names still resolve on use."""
    code = ("import sys\n"
            "import benchctl.analysis.settings\n"
            "from benchctl.analysis.filters import parse_filter_arg\n"
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'scipy','numba','pywt'}))\n"
            "from benchctl.analysis.filters import apply_filter, filter_response\n"
            "print(callable(apply_filter), callable(filter_response), 'numba' in sys.modules)\n")
    proc = _run(["-c", code])
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.split("\n")[:2] == ["[]", "True True True"]


_EAGER = ("import sys\n"
          "import benchctl.cli as cli\n"
          "for name in cli.COMMANDS: cli._command_info(name)\n"
          "assert list(cli._REGISTERED) == list(cli.COMMANDS), list(cli._REGISTERED)\n"
          "sys.argv = ['benchctl', *sys.argv[1:]]\n"
          "cli.main()\n")


@pytest.mark.parametrize("columns", [80, 52])
def test_help_is_the_same_as_with_every_command_imported(columns: int) -> None:
    """Lazy (summaries from COMMANDS) and eager (every module imported and registered, its
    own help text shortened by click) root help are identical, at two widths; the eager run
    also checks that COMMANDS lists exactly the commands the modules register, in order."""
    lazy = _run(["-m", "benchctl", "--help"], columns=columns)
    eager = _run(["-c", _EAGER, "--help"], columns=columns)
    assert lazy.returncode == eager.returncode == 0, eager.stderr[-2000:]
    assert lazy.stdout == eager.stdout
    assert "Commands:" in lazy.stdout and "calibrate" in lazy.stdout


def test_summaries_are_the_commands_first_sentences() -> None:
    import benchctl.cli as cli

    for name, (_, summary) in cli.COMMANDS.items():
        help_text = cli._LazyCommands({})[name].help or ""
        first = help_text.split("\n\n")[0].split()
        words = []
        for w in first:
            words.append(w)
            if w.endswith("."):
                break
        assert " ".join(words) == summary, name


def test_unknown_command_still_gets_a_suggestion() -> None:
    proc = _run(["-m", "benchctl", "pla", "x.yaml"])
    assert proc.returncode == 2
    assert "No such command 'pla'. Did you mean 'plan'?" in proc.stderr
