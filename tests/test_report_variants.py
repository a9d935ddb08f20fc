"""Issue 21 item 1: reports never overwrite each other; ``latest`` is the newest stamp; ``ls``
lists every report; the README tour's subset report runs as written."""

from __future__ import annotations

import json
import re
import shlex
from datetime import UTC, datetime
from pathlib import Path

import pytest
from cli_helpers import run_cli
from test_report_fixtures import campaign_text, make_results_dir, make_run_file

from benchctl.acquire import outdir

REPO = Path(__file__).resolve().parents[1]
FILES = ("report.html", "report.json", "summary.csv", "curves.h5")


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_results_dir(tmp_path_factory.mktemp("variants"), [
        {"n_frames": 20_000, "baud": 104000},
        {"n_frames": 20_000, "baud": 105000, "seed": 1},
    ], text=campaign_text("synthetic"))


def _variant_dirs(run_dir: Path) -> list[Path]:
    folder = run_dir / "reports"
    return sorted(folder.iterdir()) if folder.is_dir() else []


def test_a_variant_report_leaves_the_full_report_byte_identical(
        results: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_cli(["report", str(results), "--jobs", "1"], capsys)
    assert code == 0, err
    before = {n: (results / n).read_bytes() for n in FILES}
    assert json.loads(before["report.json"])["variant"] is None

    code, out, err = run_cli(["report", str(results), "--jobs", "1", "--only", "0",
                              "--set", "nperseg=4096"], capsys)
    assert code == 0, err
    assert {n: (results / n).read_bytes() for n in FILES} == before
    [vdir] = _variant_dirs(results)
    assert re.fullmatch(r"[0-9a-f]{8}", vdir.name)
    assert all((vdir / n).is_file() for n in FILES)
    assert f"wrote {vdir / 'report.html'}" in out
    doc = json.loads((vdir / "report.json").read_text("utf-8"))
    assert doc["variant"]["id"] == vdir.name
    assert doc["variant"]["text"] == "--only 0 --set nperseg=4096"
    assert doc["variant"]["options"] == {"only": "0", "k": [], "set": {"nperseg": 4096}}
    assert Path(doc["variant"]["of"]) == results.resolve()
    assert [r["index"] for r in doc["runs"]] == [0]
    assert doc["analysis_settings"]["nperseg"] == 4096
    page = (vdir / "report.html").read_text("utf-8")
    assert f'data-variant="{vdir.name}"' in page and "--only 0 --set nperseg=4096" in page
    href = re.search(r'<p class="variant".*?<a href="([^"]+)"', page).group(1)
    assert (vdir / href).resolve() == (results / "report.html").resolve()

    # the same options in another order and spelling: the same variant folder (rewritten,
    # saying the options as given); other options: another folder, this one untouched
    code, _, err = run_cli(["report", str(results), "--jobs", "1", "--set", "nperseg=4096.0",
                            "--only", "0"], capsys)
    assert code == 0, err
    assert _variant_dirs(results) == [vdir]
    code, _, err = run_cli(["report", str(results), "--jobs", "1", "-k", "usart_baud=105000"],
                           capsys)
    assert code == 0, err
    assert len(_variant_dirs(results)) == 2
    assert {n: (results / n).read_bytes() for n in FILES} == before
    again = json.loads((vdir / "report.json").read_bytes())["variant"]
    assert again["id"] == vdir.name and again["text"] == "--only 0 --set nperseg=4096.0"


def test_out_still_wins_and_says_what_it_is_a_variant_of(
        results: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_cli(["report", str(results), "--jobs", "1", "-k", "usart_baud=104000",
                            "--out", str(tmp_path / "mine")], capsys)
    assert code == 0, err
    doc = json.loads((tmp_path / "mine" / "report.json").read_text("utf-8"))
    assert doc["variant"]["text"] == "-k usart_baud=104000"
    page = (tmp_path / "mine" / "report.html").read_text("utf-8")
    href = re.search(r'<p class="variant".*?<a href="([^"]+)"', page).group(1)
    assert ((tmp_path / "mine") / href).resolve() == (results / "report.html").resolve()


def test_ls_lists_every_report_with_its_options(
        results: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run_cli(["report", str(results), "--jobs", "1", "--only", "1"], capsys)
    code, out, err = run_cli(["ls", str(results.parent.parent)], capsys)
    assert code == 0, err
    variant_lines = [ln.strip() for ln in out.splitlines() if ln.startswith("    report ")]
    assert any(ln.endswith("--only 1: 1 of 2 runs") for ln in variant_lines), out
    code, out, _ = run_cli(["ls", str(results.parent.parent), "--json"], capsys)
    [d] = json.loads(out)["campaigns"][0]["run_dirs"]
    assert d["reports"][0]["variant"] is None and d["reports"][0]["options"] == ""
    only1 = [r for r in d["reports"] if r["options"] == "--only 1"]
    assert len(only1) == 1 and only1[0]["runs"] == 1 and only1[0]["of"] == 2
    assert Path(only1[0]["path"]).parent.name == only1[0]["variant"]


def test_stamps_sort_by_time_then_same_second_counter() -> None:
    names = ["20250101T000000Z-10", "20250101T000000Z", "20241231T235959Z",
             "20250101T000000Z-2", "notastamp"]
    assert sorted(names, key=outdir.stamp_key) == [
        "notastamp", "20241231T235959Z", "20250101T000000Z", "20250101T000000Z-2",
        "20250101T000000Z-10"]


def _campaign_at(root: Path, name: str, when: datetime) -> Path:
    d = outdir.create_run_dir(root, name, now=when)
    text = campaign_text(name)
    (d / outdir.CAMPAIGN_COPY).write_text(text, encoding="utf-8")
    make_run_file(d / outdir.RUNS / "0000_r000.h5", n_frames=20_000, campaign=name, text=text)
    return d


def test_latest_is_the_newest_stamp_after_reporting_an_older_campaign(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    newer = _campaign_at(tmp_path, "bbb", datetime(2025, 3, 1, tzinfo=UTC))
    older = _campaign_at(tmp_path, "aaa", datetime(2024, 3, 1, tzinfo=UTC))
    code, _, err = run_cli(["report", str(older), "--jobs", "1"], capsys)
    assert code == 0, err
    assert older.stat().st_mtime_ns >= newer.stat().st_mtime_ns  # modified last
    code, out, err = run_cli(["report", str(tmp_path), "--jobs", "1"], capsys)
    assert code == 0, err
    assert f"wrote {newer / 'report.html'}" in out


def _tour_subset_command() -> list[str]:
    """The README tour's ``benchctl report … --only …`` command, as written."""
    readme = (REPO / "README.md").read_text("utf-8")
    tour = readme.split("## A short tour", 1)[1].split("```sh", 1)[1].split("```", 1)[0]
    [line] = [ln for ln in tour.splitlines() if ln.startswith("benchctl report") and "--only"
              in ln]
    return shlex.split(line.split("#", 1)[0])[1:]


def test_the_readme_tours_subset_report_runs_as_written(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """On the runs of campaigns/baud_sweep.yaml (as `make demo` leaves them, synthetic data
    with the plan's indices, ids and bauds), from the repository's working directory layout;
    no browser: --open says where the page is."""
    from benchctl.campaign.expand import expand
    from benchctl.campaign.load import load_campaign

    loaded = load_campaign(REPO / "campaigns" / "baud_sweep.yaml")
    plan = expand(loaded.campaign)
    d = outdir.create_run_dir(tmp_path / "results", loaded.campaign.name)
    (d / outdir.CAMPAIGN_COPY).write_text(loaded.text, encoding="utf-8")
    for spec in plan:
        make_run_file(d / outdir.RUNS / outdir.run_file_name(spec), index=spec.index,
                      run_id=spec.run_id, baud=spec.usart_baud, odr_hz=spec.odr_hz,
                      n_frames=30_000 if spec.usart_baud == 104000 else 500,
                      campaign=spec.campaign, text=loaded.text)
    args = _tour_subset_command()
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr("webbrowser.open", lambda *a, **k: False)
    code, out, err = run_cli([*args, "--jobs", "1"], capsys)
    assert code == 0, err
    assert f"selection: --only 3,5,7-9 -k usart_baud=104000: 1 of {len(plan)} runs" in out
    [vdir] = _variant_dirs(d)
    page = (vdir / "report.html").resolve()
    assert f"--open: no web browser could be opened here; the page is {page}" in err
    assert not (d / "report.html").exists()  # the campaign's own report is not written
