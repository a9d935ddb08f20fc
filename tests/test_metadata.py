"""Issue 21 item 6: the experiment's metadata (campaign ``metadata:``, ``run --md``) is
validated with located one-line errors, stored in every run file, shown by the report and
selectable with ``report -k key=value``."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import pytest
from cli_helpers import run_cli

import benchctl
from benchctl.acquire.runfile import read_run

CAMPAIGN = """name: meta
sweep:
  odr_hz: 100
  usart_baud: [115200, 230400]
  axis: y
capture:
  frames: 4000
metadata:
  operator: Ann
  temperature_c: 23.5
  dut: SN-0042
"""


def test_metadata_errors_name_file_line_field_and_what_is_allowed(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(CAMPAIGN + "  date: 2024-05-01\n  ok: yes\n  axis: x\n  deep: {a: 1}\n",
                   encoding="utf-8")
    code, _, err = run_cli(["validate", str(bad)], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert lines == [
        f"{bad}:12:9: metadata.date: date is not allowed (allowed: text or a "
        "number; quote a date or a word like yes)",
        f"{bad}:13:7: metadata.ok: true/false is not allowed (allowed: text or a number; "
        "quote a date or a word like yes)",
        f"{bad}:14:3: metadata: key 'axis' is a run setting (allowed: any other name, e.g. "
        "'axis_note')",
        f"{bad}:15:9: metadata.deep: dict is not allowed (allowed: text or a number; quote "
        "a date or a word like yes)",
    ], err


@pytest.mark.parametrize("item, needle", [
    ("operator", "--md operator: expected key=value"),
    ("9lives=1", "--md 9lives=1: key '9lives' is not allowed (allowed: letters"),
    ("odr_hz=3", "--md odr_hz=3: key 'odr_hz' is a run setting"),
])
def test_bad_md_is_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                   item: str, needle: str) -> None:
    c = tmp_path / "c.yaml"
    c.write_text(CAMPAIGN, encoding="utf-8")
    code, _, err = run_cli(["run", str(c), "--out", str(tmp_path / "out"), "--md", item],
                           capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and needle in err, err
    assert not (tmp_path / "out").exists()


def test_metadata_is_stored_reported_and_selectable(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    c = tmp_path / "c.yaml"
    c.write_text(CAMPAIGN, encoding="utf-8")
    out = tmp_path / "out"
    code, _, err = run_cli(["run", str(c), "--out", str(out), "--md", "operator=Bob",
                            "--md", "fixture=7", "--md", "note=after lunch"], capsys)
    assert code == 0, err
    run_dir = (out / "meta" / "latest").resolve()
    files = sorted((run_dir / "runs").glob("*.h5"))
    assert len(files) == 2
    for f in files:  # --md over the campaign's; numbers stay numbers
        assert read_run(f).metadata == {"operator": "Bob", "temperature_c": 23.5,
                                        "dut": "SN-0042", "fixture": 7, "note": "after lunch"}
    start = [json.loads(x) for x in (run_dir / "journal.jsonl").read_text().splitlines()
             if '"campaign_start"' in x]
    assert start[-1]["metadata"]["operator"] == "Bob" and start[-1]["metadata"]["fixture"] == 7
    ds = benchctl.open_run(files[0])  # the Python API carries it too (docs/api.md)
    assert ds.attrs["metadata_fixture"] == 7 and ds.attrs["metadata_operator"] == "Bob"
    assert ds.attrs["bench_kind"] == "simulated" and ds.attrs["simulated"] == 1
    code, stdout, err = run_cli(["report", str(run_dir), "--jobs", "1"], capsys)
    assert code == 0, err
    assert "metadata: operator=Bob temperature_c=23.5 dut=SN-0042 fixture=7 note=after lunch" in (
        stdout)
    doc = json.loads((run_dir / "report.json").read_text("utf-8"))
    assert doc["runs"][0]["metadata"]["fixture"] == 7
    assert doc["provenance"]["metadata"]["operator"] == [{"value": "Bob", "runs": 2}]
    page = (run_dir / "report.html").read_text("utf-8")
    assert "<td class=\"t\">metadata: dut</td><td class=\"t\">SN-0042</td>" in page

    # -k on metadata like on settings: numbers as numbers, a value no run has matches none
    code, stdout, err = run_cli(["report", str(run_dir), "--jobs", "1", "-k", "fixture=7.0",
                                 "-k", "usart_baud=230400"], capsys)
    assert code == 0, err
    assert "selection: -k fixture=7.0 -k usart_baud=230400: 1 of 2 runs" in stdout
    code, _, err = run_cli(["report", str(run_dir), "--jobs", "1", "-k", "operator=Ann"],
                           capsys)
    assert code == 2 and "matches none of the 2 runs" in err


def test_a_run_file_without_metadata_reads_as_none(tmp_path: Path) -> None:
    from test_report_fixtures import make_run_file

    f = make_run_file(tmp_path / "0000_r000.h5", n_frames=100)
    assert read_run(f).metadata == {}
    with h5py.File(f, "a") as h:  # as a file written before metadata existed
        del h["metadata"]
    assert read_run(f).metadata == {}
