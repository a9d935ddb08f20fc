"""Issue 11 item 10: ``benchctl report`` leaves no worker process and no temporary file behind
on SIGTERM/SIGINT (exit 130, earlier report files unchanged); concurrent writers of one report
never collide; report.html, report.json and summary.csv are replaced together or not at all;
report.html is fsync'd like the others.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import psutil
import pytest
from test_report_fixtures import make_results_dir
from test_runner_cli import cli_env

from benchctl.report import files, service
from benchctl.report.render import writers
from benchctl.report.render.html import page as html

TRIPLE = ("report.html", "report.json", "summary.csv")


def _leftovers(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir() if p.name.endswith(".tmp"))


@pytest.fixture(scope="module")
def big(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Four runs that keep two workers busy for several seconds."""
    return make_results_dir(tmp_path_factory.mktemp("big"),
                            [{"n_frames": 300_000, "seed": i} for i in range(4)])


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_ends_the_workers_and_leaves_the_old_report(big: Path, tmp_path: Path,
                                                             sig: signal.Signals) -> None:
    old = {}
    for name in TRIPLE:
        (big / name).write_text(f"old {name}\n")
        old[name] = (big / name).read_bytes()
    proc = subprocess.Popen([sys.executable, "-m", "benchctl", "report", str(big), "--jobs",
                             "2"], cwd=tmp_path, env=cli_env(tmp_path), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    parent = psutil.Process(proc.pid)
    workers: list[psutil.Process] = []
    deadline = time.monotonic() + 60
    while len(workers) < 2:
        assert time.monotonic() < deadline and proc.poll() is None, "no workers started"
        workers = parent.children(recursive=True)
        time.sleep(0.05)
    time.sleep(1.0)  # the workers are analysing
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1].startswith(f"benchctl: interrupted by {sig.name}")
    assert "Traceback" not in err
    _, alive = psutil.wait_procs(workers, timeout=10)
    assert alive == [], [p.pid for p in alive]
    assert _leftovers(big) == []
    assert {n: (big / n).read_bytes() for n in TRIPLE} == old


@pytest.fixture(scope="module")
def small_report(tmp_path_factory: pytest.TempPathFactory) -> service.CampaignReport:
    d = make_results_dir(tmp_path_factory.mktemp("small"), [{"n_frames": 3000}])
    report, _ = service.build_report(d, jobs=1)
    return report


def test_concurrent_writers_of_one_report_do_not_collide(small_report: service.CampaignReport,
                                                         tmp_path: Path) -> None:
    errors: list[BaseException] = []

    def writer() -> None:
        try:
            for _ in range(15):
                service.write_outputs(small_report, tmp_path)
        except BaseException as exc:  # collected for the assertion
            errors.append(exc)

    threads = [threading.Thread(target=writer) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert errors == []
    assert _leftovers(tmp_path) == []
    assert json.loads((tmp_path / "report.json").read_text("utf-8"))["runs"]


def test_the_three_files_are_replaced_together_or_not_at_all(
        small_report: service.CampaignReport, tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    for name in TRIPLE:
        (tmp_path / name).write_text(f"old {name}\n")

    def broken(report: object) -> str:
        raise RuntimeError("csv renderer failed")

    monkeypatch.setattr(writers, "summary_csv_text", broken)
    with pytest.raises(RuntimeError, match="csv renderer failed"):
        service.write_outputs(small_report, tmp_path)
    assert [(tmp_path / n).read_text() for n in TRIPLE] == [f"old {n}\n" for n in TRIPLE]
    assert _leftovers(tmp_path) == []


def test_write_html_fsyncs(small_report: service.CampaignReport, tmp_path: Path,
                           monkeypatch: pytest.MonkeyPatch) -> None:
    synced: list[int] = []
    real = files.os.fsync
    monkeypatch.setattr(files.os, "fsync", lambda fd: (synced.append(fd), real(fd))[1])
    html.write_html(small_report, tmp_path / "report.html")
    assert synced and (tmp_path / "report.html").read_text("utf-8").startswith("<!DOCTYPE html>")
