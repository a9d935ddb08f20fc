"""The same report again, nothing changed: its files are re-used, not rewritten
(benchctl.report.compute.cache.report_entry; docs/report.md, *Result cache*).

Each test works on its own copy of a small campaign (two complete runs, one failed: so
``--check`` fails, exit 1) whose run cache a first report filled. A report whose inputs did
not change prints what the first one printed (``kept`` instead of ``wrote``), exits the same,
leaves every file byte-identical and untouched, and imports neither scipy nor matplotlib; any
change takes the full path.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from cache_support import count_analyses, fix_clock, small_campaign
from cli_helpers import run_cli

from benchctl.report import service
from benchctl.report.compute.cache import codec, report_entry, store
from benchctl.report.render.terminal import print_report

FILES = report_entry.FILES
CURRENT = "report: cache: report current"


@pytest.fixture(autouse=True)
def _fixed_clock(monkeypatch: pytest.MonkeyPatch) -> None:
    fix_clock(monkeypatch)


@pytest.fixture
def analyses(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The run ids analysed."""
    return count_analyses(monkeypatch)


@pytest.fixture(scope="module")
def template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A results directory whose run cache a first report filled."""
    d = small_campaign(tmp_path_factory.mktemp("current") / "results")
    service.build_report(d, jobs=1)
    return d


@pytest.fixture
def results(template: Path, tmp_path: Path) -> Path:
    """A private copy of the template (modification times kept: its run cache is valid)."""
    return Path(shutil.copytree(template, tmp_path / "r", symlinks=True))


def _snapshot(folder: Path) -> dict[str, tuple[bytes, int]]:
    return {n: ((folder / n).read_bytes(), (folder / n).stat().st_mtime_ns) for n in FILES}


def _report(capsys: pytest.CaptureFixture[str], results: Path, *extra: str
            ) -> tuple[int, str, str]:
    return run_cli(["report", str(results), "--jobs", "1", "--check", *extra], capsys)


def test_unchanged_report_reuses_its_files_and_prints_the_same(
        results: Path, analyses: list[str], capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    code, out, err = _report(capsys, results)
    assert code == 1 and CURRENT not in err and "RUN FAIL run 2" in out  # the failed run
    before = _snapshot(results)
    doc = json.loads(before["report.json"][0])
    assert len(doc["cache_key"]) == 64
    assert doc["files_sha256"] == {n: report_entry.sha256_file(results / n)
                                   for n in FILES if n != "report.json"}
    analyses.clear()

    def no_writing(*a: Any, **kw: Any) -> Any:
        raise AssertionError("the files of a current report are not written again")

    monkeypatch.setattr(service, "write_outputs", no_writing)
    code2, out2, err2 = _report(capsys, results)
    assert code2 == code and analyses == []
    assert CURRENT in err2 and doc["generated_utc"] in err2
    assert out2 == out.replace("\nwrote ", "\nkept ")
    assert _snapshot(results) == before  # bytes and modification times: not rewritten
    code3, out3, _ = run_cli(["report", str(results), "--jobs", "1"], capsys)  # no --check
    assert code3 == 0 and "check:" not in out3 and out3 in out2


def test_a_current_report_imports_neither_scipy_nor_matplotlib(
        results: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _report(capsys, results)
    probe = ("import sys\nfrom benchctl.cli import main\n"
             f"sys.argv = ['benchctl', 'report', {str(results)!r}, '--jobs', '1', '--check']\n"
             "try:\n    main()\nexcept SystemExit as exc:\n    code = exc.code\n"
             "heavy = sorted(m for m in ('scipy', 'matplotlib', 'numba') if m in sys.modules)\n"
             "print('EXIT', code, 'HEAVY', heavy)\n")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          cwd=os.getcwd(), timeout=120)
    assert CURRENT in done.stderr, done.stderr
    assert done.stdout.endswith(f"EXIT {code} HEAVY []\n")
    assert done.stdout.removesuffix(f"EXIT {code} HEAVY []\n") == out.replace(
        "\nwrote ", "\nkept ")


def _touch_run(d: Path) -> None:
    f = d / "runs" / "0001_r001.h5"
    st = f.stat()
    os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))


def _edit_campaign(d: Path) -> None:
    (d / "campaign.yaml").write_text((d / "campaign.yaml").read_text("utf-8") + "\n# edited\n",
                                     encoding="utf-8")


def _delete_csv(d: Path) -> None:
    (d / "summary.csv").unlink()


def _edit_html(d: Path) -> None:
    p = d / "report.html"
    p.write_bytes(p.read_bytes().replace(b"</body>", b"<p>edited</p></body>", 1))


def _edit_json(d: Path) -> None:  # its key and hashes kept, a number changed
    p = d / "report.json"
    doc = json.loads(p.read_text("utf-8"))
    doc["runs"][0]["metrics"]["noise_density"]["value"] *= 2
    p.write_text(json.dumps(doc, indent=2, ensure_ascii=False), encoding="utf-8")


def _damage_entry(d: Path) -> None:
    [entry] = (d / store.FOLDER).glob(f"{report_entry.PREFIX}*.npz")
    entry.write_bytes(entry.read_bytes()[:-100])


@pytest.mark.parametrize("change", [_touch_run, _edit_campaign, _delete_csv, _edit_html,
                                    _edit_json, _damage_entry])
def test_any_change_takes_the_full_path(results: Path, change: Any,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _report(capsys, results)
    assert CURRENT not in err
    before = _snapshot(results)
    change(results)
    code2, out2, err2 = _report(capsys, results)
    assert CURRENT not in err2 and "runs reused" in err2
    assert code2 == code and "\nwrote " in out2
    after = _snapshot(results)
    if change in (_delete_csv, _edit_html, _edit_json, _damage_entry):  # same inputs: the
        assert {n: b for n, (b, _) in after.items()} == {n: b for n, (b, _) in before.items()}
    else:  # other inputs: another key
        assert json.loads(after["report.json"][0])["cache_key"] != json.loads(
            before["report.json"][0])["cache_key"]
    _, _, err3 = _report(capsys, results)  # and then that report is current
    assert CURRENT in err3


def test_other_options_or_no_cache_take_the_full_path(
        results: Path, capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    _report(capsys, results)
    for extra in (["--set", "nperseg=8192"], ["--only", "0"], ["--out", str(tmp_path / "o")],
                  ["--no-cache"]):
        _, _, err = _report(capsys, results, *extra)
        assert CURRENT not in err, extra
    # --no-cache rewrote the files (same bytes) and stored nothing: the stored report of the
    # first one still matches them
    _, _, err = _report(capsys, results, "--out", str(tmp_path / "o"))
    assert CURRENT in err
    _, _, err = _report(capsys, results, "--no-cache")
    assert CURRENT not in err
    # a variant report again is current in its own folder, and says its selection again
    code, out, err = _report(capsys, results, "--only", "0")
    assert CURRENT in err and code == 0 and "selection: --only 0" in out
    assert f"kept {results / 'reports'}" in out


def test_the_stored_report_prints_the_same_tables_on_a_terminal(results: Path) -> None:
    report, _ = service.build_report(results, jobs=1)
    tree, arrays = codec.encode(report_entry.slim(report))
    stored = codec.decode(json.loads(json.dumps(tree, allow_nan=True)), arrays,
                          type(report))
    for tty in (True, False):
        a, b = io.StringIO(), io.StringIO()
        print_report(report, a, tty=tty)
        print_report(stored, b, tty=tty)
        assert a.getvalue() == b.getvalue() and "r001" in a.getvalue()
