"""The Python API (docs/api.md): open_run (units, MCU time coordinate, attributes, raw bytes),
open_report (summary.csv's columns with their uncertainties), open_curves (ADEV with its
interval, ASD, fits), the netCDF export, and run/curves files of the older layout (no CF
``units``, no dimension scales)."""

from __future__ import annotations

import csv
import hashlib
import math
import shutil
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import xarray as xr
from cli_helpers import run_cli
from test_report_fixtures import PAPER_BENCH, campaign_text, make_results_dir, make_run_file

import benchctl
from benchctl import cli
from benchctl.acquire.runfile import read_run
from benchctl.bench import timing
from benchctl.errors import ConfigError

N = 40_000  # frames per run: enough for the noise fit (tests/test_report_cli.py)
#: (group, dimension scale, datasets attached to it) of a run file
RUN_DIMS = (("/", "sample", ("samples",)), ("raw", "byte", ("bytes",)),
            ("host", "chunk", ("chunk_times_s", "chunk_end_offsets")))


def strip_run_file(path: Path) -> None:
    """Make a run file look like one written before units/dimension scales existed."""
    with h5py.File(path, "r+") as f:
        for group, dim, names in RUN_DIMS:
            g = f[group]
            for n in names:
                g[n].dims[0].detach_scale(g[dim])
                del g[n].attrs["units"]
            del g[dim]


def strip_curves_file(path: Path) -> None:
    """Rewrite every curves.h5 column without ``units`` and dimension scales (the old layout)."""
    with h5py.File(path, "r+") as f:
        for run in f["runs"].values():
            for curve in run.values():
                cols = {k: (ds[()], str(ds.attrs["unit"])) for k, ds in curve.items()}
                for k in cols:
                    del curve[k]
                for k, (data, unit) in cols.items():
                    curve.create_dataset(k, data=data).attrs["unit"] = unit


# --------------------------------------------------------------------------- open_run


def test_open_run_has_units_mcu_time_and_provenance(tmp_path: Path) -> None:
    text = campaign_text("synthetic")
    path = make_run_file(tmp_path / "0003_r003.h5", n_frames=5000, index=3, baud=104000,
                         text=text)
    ds = benchctl.open_run(path)
    run = read_run(path)
    assert ds.sizes == {"time": 5000, "byte": 15000}
    assert (ds.acceleration.attrs["units"], ds.samples.attrs["units"],
            ds.raw.attrs["units"], ds.time.attrs["units"]) == ("g", "LSB", "byte", "s")
    np.testing.assert_array_equal(ds.samples.values, run.samples)
    np.testing.assert_array_equal(ds.acceleration.values, run.samples / 256.0)
    assert ds.raw.values.tobytes() == run.raw
    # time: monotonic, spacing = 1 / frame rate within the counter resolution
    t = ds.time.values
    assert t[0] == 0 and np.all(np.diff(t) > 0)
    true_rate = timing.predict(PAPER_BENCH.profile, 3200, 104000, 2.25e6, "pair").frame_rate_hz
    period, res = ds.attrs["frame_period_s"], ds.attrs["frame_period_resolution_s"]
    assert res == pytest.approx(1 / (1e6 * 5000))
    assert abs(period - 1 / true_rate) <= res  # ticks were rounded to the tick: ≤ 0.5 res
    np.testing.assert_allclose(np.diff(t), 1 / ds.attrs["mcu_frame_rate_hz"], rtol=1e-9)
    assert ds.attrs["time_source"] == "mcu_counters" and "TICKS" in ds.time.attrs["source"]
    # settings and provenance
    a = ds.attrs
    assert (a["odr_hz"], a["usart_baud"], a["axis"], a["read_mode"], a["index"]) == (
        3200.0, 104000, "y", "pair", 3)
    assert a["bench_url"] == "sim://" and a["simulated"] == 1 and a["bench_name"] == "paper"
    assert a["campaign_sha256"] == hashlib.sha256(text.encode()).hexdigest()
    assert a["benchctl_version"] == run.attrs["version_benchctl"] != ""
    assert a["capture_end_utc"].endswith("Z") and a["status"] == "complete"
    assert a["full_res"] == 1 and a["capture_frames"] == 5000
    # netCDF-safe as it is
    out = tmp_path / "run.nc"
    ds.to_netcdf(out, engine="h5netcdf")
    back = xr.open_dataset(out, engine="h5netcdf")
    xr.testing.assert_identical(back.load(), ds)


def test_a_run_without_counters_is_timed_by_the_prediction(tmp_path: Path) -> None:
    path = make_run_file(tmp_path / "0000_r000.attempt1.failed.h5", n_frames=10,
                         status="failed", error="device did not answer PING")
    ds = benchctl.open_run(path, raw=False)
    assert "raw" not in ds and ds.sizes["time"] == 0
    assert ds.attrs["time_source"] == "prediction"
    assert ds.attrs["frame_period_s"] == read_run(path).prediction["frame_period_s"]
    assert "frame_period_resolution_s" not in ds.attrs
    assert ds.attrs["status"] == "failed" and ds.attrs["error"] == "device did not answer PING"


def test_new_run_files_have_cf_units_and_real_dimensions(tmp_path: Path) -> None:
    path = make_run_file(tmp_path / "0000_r000.h5", n_frames=3000)
    with h5py.File(path, "r") as f:
        assert f["samples"].attrs["units"] == f["samples"].attrs["unit"] == "LSB"
        assert f["host/chunk_times_s"].attrs["units"] == "s"
        for group, dim, _ in RUN_DIMS:
            assert f[group][dim].id.get_storage_size() == 0  # a bare dimension: no bytes
    plain = xr.open_dataset(path, engine="h5netcdf")
    assert dict(plain.sizes) == {"sample": 3000} and plain.samples.attrs["units"] == "LSB"
    assert dict(xr.open_dataset(path, engine="h5netcdf", group="raw").sizes) == {"byte": 9000}
    assert set(xr.open_dataset(path, engine="h5netcdf", group="host").sizes) == {"chunk"}
    # the dimension bookkeeping is not metadata for the reader
    assert "DIMENSION_LIST" not in read_run(path).sample_attrs


def test_old_run_files_still_open(tmp_path: Path) -> None:
    new = make_run_file(tmp_path / "new" / "0000_r000.h5", n_frames=3000)
    old = tmp_path / "old" / new.name
    old.parent.mkdir()
    shutil.copy(new, old)
    strip_run_file(old)
    with h5py.File(old, "r") as f:  # it is the old layout now
        assert "sample" not in f and "units" not in f["samples"].attrs
        assert "DIMENSION_LIST" not in f["samples"].attrs
    alone = xr.open_dataset(old, engine="h5netcdf", phony_dims="sort")  # xarray alone:
    assert [str(d) for d in alone.sizes] == ["phony_dim_0"]  # a placeholder dimension
    a, b = benchctl.open_run(new), benchctl.open_run(old)
    xr.testing.assert_identical(a.drop_attrs(), b.drop_attrs())
    assert {k: v for k, v in a.attrs.items() if k != "run_file"} == {
        k: v for k, v in b.attrs.items() if k != "run_file"}
    assert read_run(old).sample_attrs == {k: v for k, v in read_run(new).sample_attrs.items()
                                          if k != "units"}


def test_open_run_refuses_a_foreign_file_in_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "x.h5"
    bad.write_bytes(b"not hdf5")
    with pytest.raises(ConfigError) as exc:
        benchctl.open_run(bad)
    assert str(bad) in str(exc.value) and "\n" not in str(exc.value)


# --------------------------------------------------------------------------- report and curves


@pytest.fixture(scope="module")
def reported(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A reported results directory: two analysed runs (baud swept) and a failed one."""
    d = make_results_dir(tmp_path_factory.mktemp("api"), [
        {"n_frames": N, "baud": 104000},
        {"n_frames": N, "baud": 105000, "seed": 1},
        {"n_frames": 10, "status": "failed", "error": "device did not answer PING"},
    ])
    old = sys.argv
    sys.argv = ["benchctl", "report", str(d), "--jobs", "1"]
    try:
        cli.main()
    except SystemExit as exc:
        assert not exc.code, exc.code
    finally:
        sys.argv = old
    return d


def _csv_value(text: str) -> object:
    if text == "":
        return None
    try:
        return float(text)
    except ValueError:
        return text


def test_open_report_is_summary_csv_with_intervals(reported: Path) -> None:
    df = benchctl.open_report(reported)
    with (reported / "summary.csv").open(encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    titles, body = rows[0], rows[1:]
    names = [t.split(" [", 1)[0] for t in titles]
    assert list(df.index) == [r[names.index("run_id")] for r in body] == ["r000", "r001", "r002"]
    csv_cols = [n for n in names if n != "run_id"]
    assert list(df.columns[:len(csv_cols)]) == csv_cols  # same columns, same order
    for title, name in zip(titles, names, strict=True):  # units as summary.csv names them
        if name != "run_id":
            unit = title[len(name) + 2:-1] if title != name else ""
            assert df.attrs["units"][name] == unit, name
    for r in body:
        row = df.loc[r[names.index("run_id")]]
        for name, text in zip(names, r, strict=True):
            if name == "run_id":
                continue
            want, got = _csv_value(text), row[name]
            if want is None:
                assert got is None or (isinstance(got, float) and math.isnan(got)), name
            elif isinstance(want, float):
                assert float(got) == want, name
            else:
                assert str(got) == want, name
    good = df[df.status == "complete"]
    assert len(good) == 2
    assert (good.noise_density_low < good.noise_density).all()
    assert (good.noise_density < good.noise_density_high).all()
    assert (good.mean_repeats_stderr > 0).all()
    assert (good.velocity_random_walk_low < good.velocity_random_walk).all()
    assert (good.velocity_random_walk < good.velocity_random_walk_high).all()
    unsupported = good[good.bias_instability.isna()]  # a term the data do not support:
    assert len(unsupported) and (unsupported.bias_instability_upper_bound > 0).all()  # bound
    assert df.attrs["units"]["noise_density"] == "µg/√Hz"
    assert "usart_baud" in df.attrs["swept"] and "odr" not in df.attrs["swept"]
    assert df.attrs["uncertainty"]["mean_repeats"].startswith("1σ standard error")
    assert df.attrs["run_notes"]["r000"] and isinstance(df.attrs["notes"], list)
    assert df.loc["r000", "capture_frames"] == N and df.loc["r000", "range_g"] == 2


def test_open_report_refuses_a_missing_or_foreign_report(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"no report\.json"):
        benchctl.open_report(tmp_path)
    (tmp_path / "report.json").write_text('{"schema": 1, "runs": []}', encoding="utf-8")
    with pytest.raises(ConfigError, match=r"schema 1 is not supported \(allowed: 2"):
        benchctl.open_report(tmp_path)


def test_open_curves_gives_adev_with_interval_asd_and_fits(reported: Path,
                                                           tmp_path: Path) -> None:
    curves = benchctl.open_curves(reported)
    assert list(curves) == ["r000", "r001"]
    c = curves["r000"]
    assert (c.tau_s.attrs["units"], c.adev_g.attrs["units"], c.f_hz.attrs["units"],
            c.psd_asd_ug_rthz.attrs["units"]) == ("s", "g", "Hz", "µg/√Hz")
    assert c.adev_g.dims == ("tau_s",) and c.psd_asd_ug_rthz.dims == ("f_hz",)
    assert np.all(np.diff(c.tau_s.values) > 0)
    assert (c.adev_ci_low_g < c.adev_g).all() and (c.adev_g < c.adev_ci_high_g).all()
    assert c.attrs["run_id"] == "r000" and c.attrs["usart_baud"] == 104000
    # the fit on the ADEV's τ, NaN outside its range, values as in curves.h5
    fit = c.fit_ieee952_adev_g
    inside = ~np.isnan(fit.values)
    with h5py.File(reported / "curves.h5", "r") as f:
        stored = f["runs/0000_r000/fit_ieee952"]
        np.testing.assert_array_equal(c.tau_s.values[inside], stored["tau_s"][()])
        np.testing.assert_array_equal(fit.values[inside], stored["adev_g"][()])
        assert 0 < inside.sum() < c.tau_s.size or inside.all()
        assert fit.attrs["N_supported"] in (0, 1) and "tau_min_s" in fit.attrs
    # curves.h5 itself opens with xarray, group by group, with a tau_s coordinate
    direct = xr.open_dataset(reported / "curves.h5", engine="h5netcdf",
                             group="runs/0000_r000/adev")
    np.testing.assert_array_equal(direct.tau_s.values, c.tau_s.values)
    assert direct.adev_g.attrs["units"] == "g"
    # a curves file of the old layout gives the same Datasets
    old = tmp_path / "curves.h5"
    shutil.copy(reported / "curves.h5", old)
    strip_curves_file(old)
    alone = xr.open_dataset(old, engine="h5netcdf", group="runs/0000_r000/adev",
                            phony_dims="sort")
    assert "tau_s" not in alone.coords and all(str(d).startswith("phony_dim")
                                               for d in alone.sizes)
    for key, ds in benchctl.open_curves(old).items():
        xr.testing.assert_identical(ds, curves[key])


# --------------------------------------------------------------------------- netCDF export


def test_netcdf_export_opens_with_xarray(reported: Path, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    run_file = reported / "runs" / "0000_r000.h5"
    code, out, err = run_cli(["export", str(run_file), "--what", "samples", "--what", "adev",
                              "--what", "psd", "--format", "netcdf", "--out", str(tmp_path)],
                             capsys)
    assert code == 0, err
    assert sorted(Path(p).name for p in out.split()) == [
        "0000_r000.adev.nc", "0000_r000.psd.nc", "0000_r000.samples.nc"]
    s = xr.open_dataset(tmp_path / "0000_r000.samples.nc")
    ref = benchctl.open_run(run_file, raw=False)
    assert (s.acceleration.attrs["units"], s.samples.attrs["units"], s.time.attrs["units"]) == (
        "g", "LSB", "s")
    np.testing.assert_array_equal(s.time.values, ref.time.values)
    np.testing.assert_array_equal(s.samples.values, ref.samples.values)  # re-decoded = stored
    assert s.attrs["time_source"] == "mcu_counters" and s.attrs["simulated"] == 1
    a = xr.open_dataset(tmp_path / "0000_r000.adev.nc")
    assert a.adev_g.dims == ("tau_s",) and a.tau_s.attrs["units"] == "s"
    assert (a.adev_ci_low_g < a.adev_g).all()
    p = xr.open_dataset(tmp_path / "0000_r000.psd.nc")
    assert p.psd_asd_ug_rthz.attrs["units"] == "µg/√Hz" and p.f_hz.attrs["units"] == "Hz"


def test_an_unknown_export_format_is_one_line(reported: Path, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_cli(["export", str(reported / "runs" / "0000_r000.h5"), "--format",
                            "xls", "--out", str(tmp_path)], capsys)
    assert code == 2
    assert err.strip() == ("benchctl: --format: 'xls' is not allowed (allowed: csv, npz, "
                           "netcdf)")
