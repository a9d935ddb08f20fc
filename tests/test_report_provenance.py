"""Issue 21 item 2: the report's provenance block (html and report.json) from the run files:
bench URL and whether the data are simulated (a banner), firmware, capture times, campaign
hash, benchctl version and commit, hosts, analysis settings and where each came from."""

from __future__ import annotations

import hashlib
import json
import subprocess
from pathlib import Path

import pytest
from test_report_fixtures import PAPER_BENCH, campaign_text, make_results_dir

from benchctl.acquire import store
from benchctl.bench.config import BenchConfig
from benchctl.report import service
from benchctl.report.compute.options import make_selection
from benchctl.report.compute.provenance import bench_kind


def _report(d: Path, **kw: object) -> tuple[dict, str]:
    report, _ = service.build_report(d, jobs=1, **kw)  # type: ignore[arg-type]
    written = service.write_outputs(report)
    folder = written[0].parent
    return (json.loads((folder / "report.json").read_text("utf-8")),
            (folder / "report.html").read_text("utf-8"))


def test_simulated_runs_get_a_banner_and_a_provenance_block(tmp_path: Path) -> None:
    text = campaign_text("prov", analysis="  nperseg: 8192\n")
    d = make_results_dir(tmp_path, [{"n_frames": 20_000}, {"n_frames": 20_000, "seed": 1}],
                         campaign="prov", text=text)
    doc, page = _report(d, sets={"overlap": 0.25})
    p = doc["provenance"]
    assert p["kind"] == "simulated" and p["not_hardware_runs"] == 2
    assert p["benches"] == [{"value": "paper (sim://)", "runs": 2}]
    assert p["campaign_sha256"] == [{"value": hashlib.sha256(text.encode()).hexdigest(),
                                     "runs": 2}]
    assert p["firmware"] == [{"value": "not recorded", "runs": 2}]  # no *IDN? in these files
    assert p["capture_start_utc"] <= p["capture_end_utc"]
    assert p["capture_software"][0]["value"].startswith("benchctl ")
    assert p["report_software"]["benchctl"] == doc["versions"]["benchctl"]
    src = p["analysis_settings_source"]
    assert (src["nperseg"], src["overlap"], src["tau_grid"]) == ("campaign", "--set", "default")
    assert 'data-simulated="yes"' in page and "<b>Simulated bench</b>" in page
    assert '<section class="provenance" id="provenance">' in page
    assert '<td class="t">nperseg</td><td class="t">8192</td><td class="t">campaign</td>' in page
    assert '<td class="t">overlap</td><td class="t">0.25</td><td class="t">--set</td>' in page
    assert '<td class="t">data from</td><td class="t">simulated</td>' in page
    n = len(doc["analysis_settings"])
    assert (f"Analysis settings: {n}, not at their defaults: nperseg=8192 (campaign); "
            "overlap=0.25 (--set)</summary>") in page


def test_hardware_runs_have_no_banner_and_mixed_values_are_counted(tmp_path: Path) -> None:
    hw = BenchConfig(name="lab1", port={"url": "/dev/ttyUSB7"},  # type: ignore[arg-type]
                     profile=PAPER_BENCH.profile)
    d = make_results_dir(tmp_path, [{"n_frames": 20_000, "bench": hw}])
    doc, page = _report(d)
    assert doc["provenance"]["kind"] == "hardware"
    assert "data-simulated" not in page and "Simulated bench" not in page
    d2 = make_results_dir(tmp_path / "b", [{"n_frames": 20_000, "bench": hw},
                                           {"n_frames": 20_000, "seed": 1}])
    doc, page = _report(d2)
    assert doc["provenance"]["kind"] == "mixed"
    assert "the data of 1 of 2 runs come from software (simulated; bench" in page
    assert "lab1 (/dev/ttyUSB7) (1 run); paper (sim://) (1 run)" in page


def test_a_selection_reports_the_provenance_of_its_runs_only(tmp_path: Path) -> None:
    hw = BenchConfig(name="lab1", port={"url": "/dev/ttyUSB7"},  # type: ignore[arg-type]
                     profile=PAPER_BENCH.profile)
    d = make_results_dir(tmp_path, [{"n_frames": 20_000, "bench": hw},
                                    {"n_frames": 20_000, "seed": 1}])
    doc, _ = _report(d, selection=make_selection("0", None))
    assert doc["provenance"]["kind"] == "hardware" and doc["provenance"]["runs"] == 1


@pytest.mark.parametrize("url, board, kind", [
    ("sim://paper?config=x.yaml", "sim-paper", "simulated"),
    ("/tmp/benchctl-sil.tty", "host-sil", "software in the loop"),
    ("socket://127.0.0.1:4000", "stm32vldiscovery-qemu", "emulated"),
    ("/dev/ttyUSB0", "stm32f103-bluepill", "hardware"),
])
def test_bench_kind(url: str, board: str, kind: str) -> None:
    assert bench_kind(url, board) == kind


def test_git_commit_is_optional(monkeypatch: pytest.MonkeyPatch) -> None:
    store.source_commit.cache_clear()
    try:
        monkeypatch.setenv("PATH", "")  # no git to run: no commit, no failure
        assert store.source_commit() is None
        monkeypatch.undo()
        store.source_commit.cache_clear()
        repo = Path(store.__file__).resolve().parents[2]
        try:
            head = subprocess.run(["git", "-C", str(repo), "rev-parse", "HEAD"],
                                  capture_output=True, text=True, check=True).stdout.strip()
        except (OSError, subprocess.CalledProcessError):
            pytest.skip("benchctl does not run from a git checkout with git installed")
        got = store.source_commit()
        assert got is not None and head.startswith(got.removesuffix("+dirty"))
    finally:
        store.source_commit.cache_clear()
