"""`benchctl analyze`: run files and CSV recordings (synthetic and a real published one)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from test_report_cli import run_cli
from test_report_fixtures import make_run_file

import benchctl

SHARED = Path(os.environ.get("BENCHCTL_SHARED")
              or Path(benchctl.__file__).resolve().parents[1].parent / "shared")
ADIS = SHARED / "realdata" / "adis16405_smac" / "adis16405_imu1_accel_g.csv"


def test_analyze_run_file(tmp_path: Path, monkeypatch, capsys) -> None:
    p = make_run_file(tmp_path / "0000_r000.h5", n_frames=30_000, odr_hz=100.0, baud=19200)
    code, out, err = run_cli(["analyze", str(p)], monkeypatch, capsys)
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0] == "run r000 (index 0) status=complete"
    assert lines[1] == "raw bytes re-decoded: 30000 samples, identical to the stored samples"
    got = dict(ln.split(" = ", 1) for ln in lines if " = " in ln and not ln.startswith("fit "))
    assert got["repeats"] == "6"  # 576.6 frames/s over 97.2 updates/s
    assert float(got["update_rate"].split()[0]) == pytest.approx(97.2, rel=0.01)
    code, out, _ = run_cli(["analyze", str(p), "--json"], monkeypatch, capsys)
    doc = json.loads(out)
    rate = doc["metrics"]["update_rate"]  # the phase-connected fit, with its standard error
    assert rate["value"] == pytest.approx(97.2, rel=1e-3) and rate["unit"] == "Hz"
    assert rate["uncertainty"] == "stderr" and 0 < rate["stderr"] < 1e-3


def _csv(path: Path, header: str, rows: list[str]) -> Path:
    path.write_text(header + "\n" + "\n".join(rows) + "\n", encoding="utf-8")
    return path


def test_analyze_csv_in_g_and_lsb(tmp_path: Path, monkeypatch, capsys) -> None:
    rng = np.random.default_rng(3)
    fs, density_ug = 200.0, 400.0
    x = rng.standard_normal(200_000) * density_ug * 1e-6 * np.sqrt(fs / 2)
    p = _csv(tmp_path / "rec.csv", "t_s,ax_g", [f"{i / fs},{float(v)!r}" for i, v in enumerate(x)])
    code, out, err = run_cli(["analyze", str(p), "--rate", "200", "--column", "ax_g",
                              "--unit", "g", "--json"], monkeypatch, capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert doc["metrics"]["noise_density"]["value"] == pytest.approx(density_ug, rel=0.05)
    assert "repeats" not in doc["metrics"]
    lsb = np.round(x * 1000).astype(int)  # 1000 LSB/g
    p2 = _csv(tmp_path / "lsb.csv", "ax", [str(v) for v in lsb])
    code, out, err = run_cli(["analyze", str(p2), "--rate", "200", "--column", "ax",
                              "--unit", "LSB", "--lsb-per-g", "1000", "--json"],
                             monkeypatch, capsys)
    assert code == 0, err
    doc = json.loads(out)
    metrics = doc["metrics"]
    assert metrics["noise_density"]["value"] == pytest.approx(density_ug, rel=0.06)
    # no frames, no counters: no repeat analysis in LSB (docs/report.md); torn reads: none here
    assert not {"repeats", "mean_repeats", "update_rate"} & set(metrics)
    assert metrics["torn_reads"]["value"] == 0 and doc["warnings"] == []
    assert doc["torn"]["noise_density_raw"] == doc["torn"]["noise_density_repaired"]


@pytest.mark.parametrize(("args", "expect"), [
    (["--rate", "100", "--column", "ax"], "needs --unit"),
    (["--rate", "100", "--column", "nope", "--unit", "g"],
     "--column 'nope' not in the header (allowed: t_s, ax)"),
    (["--rate", "0", "--column", "ax", "--unit", "g"], "--rate: 0 is not allowed"),
    (["--rate", "100", "--column", "ax", "--unit", "g", "--lsb-per-g", "256"],
     "--lsb-per-g: 256 is not allowed"),
    (["--rate", "100", "--column", "ax", "--unit", "g"], ":4:6: ax: 'oops' is not a number"),
])
def test_analyze_csv_errors(args: list[str], expect: str, tmp_path: Path, monkeypatch,
                            capsys) -> None:
    p = _csv(tmp_path / "r.csv", "t_s,ax", ["0.00,0.1", "0.01,0.2", "0.02,oops"])
    code, out, err = run_cli(["analyze", str(p), *args], monkeypatch, capsys)
    assert code == 2
    assert expect in err and len(err.strip().splitlines()) == 1
    assert "Traceback" not in out + err


@pytest.mark.parametrize("kind", ["missing", "foreign", "csv_opts_on_h5"])
def test_analyze_bad_run_file(kind: str, tmp_path: Path, monkeypatch, capsys) -> None:
    p = tmp_path / "x.h5"
    args = ["analyze", str(p)]
    if kind == "foreign":
        p.write_bytes(b"not hdf5 at all")
    elif kind == "csv_opts_on_h5":
        make_run_file(p, n_frames=1000)
        args += ["--rate", "10"]
    code, _, err = run_cli(args, monkeypatch, capsys)
    assert code == 2
    assert err.startswith("benchctl: ") and len(err.strip().splitlines()) == 1


@pytest.mark.slow
@pytest.mark.skipif(not ADIS.is_file(), reason=f"real recording not available: {ADIS}")
def test_analyze_real_adis16405_matches_published_allan_minimum(monkeypatch, capsys) -> None:
    """SMAC-Group avar::adis_av: x-axis ADEV minimum 0.292 mg at τ = 10.24 s (100 Hz, 1 M)."""
    code, out, err = run_cli(["analyze", str(ADIS), "--rate", "100", "--column", "accel_x_g",
                              "--unit", "g", "--json"], monkeypatch, capsys)
    assert code == 0, err
    m = json.loads(out)["metrics"]
    assert m["frames"]["value"] == 1_000_000
    assert m["tau_at_adev_min"]["value"] == pytest.approx(10.24)
    assert m["adev_min"]["value"] == pytest.approx(292.0, rel=0.005)
    assert m["adev_min"]["unit"] == "µg"


def test_analyze_text_prints_every_note_of_the_json(tmp_path: Path, monkeypatch,
                                                    capsys) -> None:
    """Issue 21: the notes that qualify numbers (e.g. why no comb was counted) are in the
    text output too, not only in --json."""
    f = make_run_file(tmp_path / "0000_r000.h5", n_frames=20_000)
    code, out, err = run_cli(["analyze", str(f), "--json"], monkeypatch, capsys)
    assert code == 0, err
    notes = json.loads(out)["notes"]
    assert notes
    code, out, err = run_cli(["analyze", str(f)], monkeypatch, capsys)
    assert code == 0, err
    for k, note in enumerate(notes, 1):
        assert f"note {k}: {note}" in out.splitlines()
