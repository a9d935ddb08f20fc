"""Curves as data: Curve extraction, the curves file, export_runs (CSV/NPZ), Kalibr yaml."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np
import pytest
import yaml

from benchctl.analysis import analyze_samples
from benchctl.report.compute import curves as cv
from benchctl.report.compute.analyse import fill_report
from benchctl.report.compute.outcome import from_recording
from benchctl.report.model import RunReport
from benchctl.report.tools.export import export_runs, metrics_csv_text, run_key
from benchctl.report.tools.kalibr import G, kalibr_yaml


@pytest.fixture(scope="module")
def recording():
    rng = np.random.default_rng(3)
    n_density = 300e-6  # g/√Hz one-sided white ASD
    fs = 100.0
    x = rng.normal(0, n_density * np.sqrt(fs / 2), 200_000)
    return analyze_samples(x, fs)


def _run(rec) -> RunReport:
    """The report of ``rec`` as ``benchctl analyze`` builds it (metrics, uncertainties)."""
    r = RunReport(path="x.h5", run_id="abcd", index=3, status="complete",
                  metrics={"frame_rate": 100.0})
    fill_report(r, from_recording(rec))
    r.curves = cv.recording_curves(rec)
    return r


def test_curves_hold_full_resolution_and_fits_only_in_their_range(recording) -> None:
    c = cv.recording_curves(recording)
    assert np.array_equal(c["adev"].columns["adev_g"], recording.allan.adev_g)
    assert np.array_equal(c["psd"].columns["f_hz"], recording.psd.freq_hz)
    assert c["psd"].units["asd_ug_rthz"] == "µg/√Hz"
    fit = c["fit_ieee952"]
    tau = fit.columns["tau_s"]
    assert tau.min() >= recording.fit.tau_min_s * (1 - 1e-12)
    assert tau.max() <= recording.fit.tau_max_s * (1 + 1e-12)
    assert np.allclose(fit.columns["adev_g"] ** 2, recording.fit.model_avar_g2(tau))
    with pytest.raises(ValueError, match="differ in length"):
        cv.Curve({"a": np.zeros(2), "b": np.zeros(3)}, {"a": "1", "b": "1"})


def test_curves_file_round_trip(tmp_path: Path, recording) -> None:
    run = _run(recording)
    p = cv.write_curves(tmp_path / "curves.h5", [(run_key(run), {"odr_hz": 100.0}, run.curves)],
                        {"campaign": "c"})
    back = cv.read_curves(p)[run_key(run)]
    assert set(back) == set(run.curves)
    for name, c in run.curves.items():
        for col, arr in c.columns.items():
            assert np.array_equal(back[name].columns[col], arr)
            assert back[name].units[col] == c.units[col]
    assert not list(tmp_path.glob(".*tmp"))


def test_export_csv_and_npz(tmp_path: Path, recording) -> None:
    run = _run(recording)
    paths = export_runs([run], tmp_path / "csv", ["adev", "psd", "metrics"], "csv")
    names = sorted(p.name for p in paths)
    assert "0003_abcd.adev.csv" in names and "0003_abcd.psd.csv" in names
    assert "0003_abcd.fit_ieee952.csv" in names and "metrics.csv" in names
    rows = list(csv.reader((tmp_path / "csv" / "0003_abcd.adev.csv").open()))
    assert rows[0][:2] == ["tau_s [s]", "adev_g [g]"]
    assert np.allclose([float(r[1]) for r in rows[1:]], recording.allan.adev_g, rtol=1e-15)
    npz = export_runs([run], tmp_path / "npz", ["adev"], "npz")
    with np.load(npz[0]) as z:
        assert np.array_equal(z["adev.tau_s"], recording.allan.tau_s)
        assert str(z["adev.adev_g.unit"]) == "g"
    text = metrics_csv_text([run])
    assert text.splitlines()[0] == ("index,run_id,metric,value,unit,uncertainty,stderr,low,high,"
                                    "confidence,upper_bound")
    assert any(line.startswith("3,abcd,noise_density,") for line in text.splitlines())
    rows = {r["metric"]: r for r in csv.DictReader(io.StringIO(text))}
    n = rows["velocity_random_walk"]  # white noise: N supported, with its 1σ interval
    assert n["uncertainty"] == "interval" and n["confidence"] == "0.683"
    assert float(n["low"]) < float(n["value"]) < float(n["high"])
    bounded = [r for r in rows.values() if r["uncertainty"] == "upper_bound"]
    assert bounded and all(r["value"] == "" and float(r["upper_bound"]) > 0 for r in bounded)


def test_export_rejects_unknown_kind_and_format(tmp_path: Path, recording) -> None:
    from benchctl.errors import ConfigError

    with pytest.raises(ConfigError, match=r"--what: 'tau' is not allowed"):
        export_runs([_run(recording)], tmp_path, ["tau"])
    with pytest.raises(ConfigError, match=r"--format: 'xls' is not allowed"):
        export_runs([_run(recording)], tmp_path, ["adev"], "xls")


def test_kalibr_maps_n_and_k_to_si(tmp_path: Path, recording) -> None:
    fit = recording.fit
    doc = yaml.safe_load(kalibr_yaml(fit, 100.0))
    n = fit.terms["N"]
    assert n.supported
    assert doc["accelerometer_noise_density"] == pytest.approx(n.value * G, rel=1e-5)
    k = fit.terms["K"]
    kv = k.value if k.supported else k.upper_bound
    assert doc["accelerometer_random_walk"] == pytest.approx(kv * G, rel=1e-5)
    assert doc["update_rate"] == 100.0
    # N of white noise with one-sided ASD 300 µg/√Hz is 300/√2 µg/√Hz
    assert n.value == pytest.approx(300e-6 / np.sqrt(2), rel=0.05)
    paths = export_runs([_run(recording)], tmp_path, ["metrics"], kalibr=True)
    assert yaml.safe_load(paths[-1].read_text())["accelerometer_noise_density"] == (
        doc["accelerometer_noise_density"])


def test_report_json_carries_the_adev_table(recording) -> None:
    from benchctl.report.render.writers import run_to_json

    doc = run_to_json(_run(recording))
    assert doc["adev"]["units"]["tau_s"] == "s"
    assert doc["adev"]["tau_s"] == pytest.approx(list(recording.allan.tau_s))
    assert doc["adev"]["ci_high_g"] == pytest.approx(list(recording.allan.ci_high_g))
