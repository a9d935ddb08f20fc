"""``benchctl export``: a run's curves, samples and metrics as files for other tools.

What (``--what``): ``adev`` (τ, ADEV, CI, EDF, α — and the fit curves over their fit
ranges), ``psd`` (the sample PSD, and the torn-event spectrum when it was computed); both
with each noise-reduction filter's curves (``adev_filter<i>``, ``fit_ieee952_filter<i>``,
``psd_filter<i>``),
``samples`` (decoded samples: index, time s, LSB, g), ``metrics`` (one long table: run, metric,
value, unit). Formats: ``csv`` (one file per run and curve, header ``column [unit]``),
``npz`` (one file per run and kind, arrays named ``<curve>.<column>``, units in
``<curve>.<column>.unit``) or ``netcdf`` (one netCDF-4 file per run and kind, for
``xarray.open_dataset``: the curves as :func:`benchctl.report.tools.netcdf.curves_dataset`
lays them out, the samples as :func:`benchctl.report.tools.run_dataset.run_dataset` does,
without the raw bytes; the metrics stay metrics.csv). ``--kalibr`` also writes a Kalibr
``imu.yaml`` per run (:mod:`benchctl.report.tools.kalibr`). File names start with
``<index>_<run_id>``.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchctl.acquire.runfile import read_run
from benchctl.analysis.fit.model import NoiseTerm
from benchctl.errors import ConfigError
from benchctl.report.compute.curves import Curve, curve_csv_text
from benchctl.report.metrics import METRICS
from benchctl.report.model import RunReport
from benchctl.report.tools.kalibr import kalibr_yaml

KINDS = ("adev", "psd", "samples", "metrics")
FORMATS = ("csv", "npz", "netcdf")
#: curve names exported per kind (those a run has)
CURVES_OF = {
    "adev": ("adev", "fit_ieee952", "fit_bench", "adev_raw", "fit_ieee952_raw", "fit_bench_raw"),
    "psd": ("psd", "psd_raw", "torn_psd"),
}
#: per noise-reduction filter i: curve-name prefixes (+ i) exported per kind
FILTER_CURVES_OF = {"adev": ("adev_filter", "fit_ieee952_filter"), "psd": ("psd_filter",)}


def curve_names(run: RunReport, kind: str) -> list[str]:
    """Names of the run's curves of ``kind`` (``adev``/``psd``): the fixed ones it has, then
    each filter's (``adev_filter<i>``, ``fit_ieee952_filter<i>``; ``psd_filter<i>``)."""
    names = [n for n in CURVES_OF[kind] if n in run.curves]
    for prefix in FILTER_CURVES_OF[kind]:
        names += sorted((n for n in run.curves
                         if n.startswith(prefix) and n[len(prefix):].isdigit()),
                        key=lambda n, p=prefix: int(n[len(p):]))
    return names


def run_key(run: RunReport) -> str:
    """``<index>_<run_id>``: the stem used by every exported file of a run."""
    return f"{run.index:04d}_{run.run_id}"


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8", newline="")
    return path


def _npz(path: Path, curves: dict[str, Curve]) -> Path:
    arrays: dict[str, np.ndarray] = {}
    for name, c in curves.items():
        for col, arr in c.columns.items():
            arrays[f"{name}.{col}"] = np.asarray(arr)
            arrays[f"{name}.{col}.unit"] = np.asarray(c.units[col])
    np.savez(path, **arrays)
    return path


def samples_curve(run: RunReport) -> Curve:
    """Decoded samples of a run file: index, time (s, at the MCU frame rate), LSB, g."""
    data = read_run(Path(run.path))
    lsb = data.redecode()
    rate = run.metrics.get("frame_rate")
    if not rate:
        raise ConfigError(f"{run.path}: no frame rate known; samples cannot be timed")
    lsb_per_g = float(data.sample_attrs["lsb_per_g"])
    idx = np.arange(lsb.size, dtype=np.int64)
    return Curve(columns={"index": idx, "t_s": idx / float(rate), "value_lsb": lsb,
                          "value_g": lsb / lsb_per_g},
                 units={"index": "1", "t_s": "s", "value_lsb": "LSB", "value_g": "g"},
                 attrs={"frame_rate_hz": float(rate), "lsb_per_g": lsb_per_g})


def _netcdf(path: Path, run: RunReport, kind: str) -> Path:
    """One run's ``kind`` as a netCDF-4 file: the samples re-decoded from the raw bytes on
    their MCU time coordinate (no raw bytes), or the kind's curves."""
    from benchctl.report.tools.netcdf import curves_dataset, flat_settings, write_netcdf
    from benchctl.report.tools.run_dataset import run_dataset

    if kind == "samples":
        data = read_run(Path(run.path))
        ds = run_dataset(data, raw=False, samples=data.redecode())
        ds["samples"].attrs["long_name"] += ", re-decoded from the raw bytes"
    else:
        ds = curves_dataset({n: run.curves[n] for n in curve_names(run, kind)},
                            {"index": run.index, "run_id": run.run_id,
                             **flat_settings(run.settings)})
    return write_netcdf(ds, path)


#: the uncertainty columns of metrics.csv (empty where the metric has none of that kind)
UNCERTAINTY_COLUMNS = ("uncertainty", "stderr", "low", "high", "confidence", "upper_bound")


def metrics_csv_text(runs: Sequence[RunReport]) -> str:
    """Every metric of every run: ``index,run_id,metric,value,unit`` and its uncertainty
    (``uncertainty`` = its kind, ``stderr``, ``low``, ``high``, ``confidence``,
    ``upper_bound``: :class:`benchctl.report.model.Uncertainty`), full precision; a fit term
    the data do not support has an empty value and its ``upper_bound``."""
    def cell(v: object) -> object:
        return "" if v is None else repr(v) if isinstance(v, float) else v

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["index", "run_id", "metric", "value", "unit", *UNCERTAINTY_COLUMNS])
    for r in runs:
        for name, m in METRICS.items():
            v, u = r.metrics.get(name), r.uncertainty.get(name)
            if v is None and u is None:
                continue
            extra = [""] * len(UNCERTAINTY_COLUMNS) if u is None else [
                u.kind, *(cell(getattr(u, k)) for k in UNCERTAINTY_COLUMNS[1:])]
            w.writerow([r.index, r.run_id, name, cell(v), m.unit, *extra])
    return buf.getvalue()


def _terms_from_attrs(attrs: dict) -> dict[str, NoiseTerm]:
    out = {}
    for name in ("Q", "N", "B", "K", "R"):
        if f"{name}_supported" not in attrs:
            continue

        def get(key: str, n: str = name) -> float | None:
            v = attrs.get(f"{n}_{key}")
            return None if v is None else float(v)

        out[name] = NoiseTerm(name=name, unit=str(attrs.get(f"{name}_unit", "")),
                              supported=bool(attrs[f"{name}_supported"]), value=get("value"),
                              low=get("low"), high=get("high"), upper_bound=get("upper_bound"))
    return out


class _FitView:
    """The fit terms and its adequacy (curve attributes) as
    :func:`benchctl.report.tools.kalibr.kalibr_yaml` reads them."""

    def __init__(self, terms: dict[str, NoiseTerm], attrs: dict[str, Any]) -> None:
        self.terms = terms
        adequate = attrs.get("model_adequate")
        self.model_adequate = None if adequate is None else bool(adequate)
        chi = attrs.get("chi2_per_dof")
        self.chi2_per_dof = None if chi is None else float(chi)


def export_runs(runs: Sequence[RunReport], out_dir: Path, what: Sequence[str],
                fmt: str = "csv", kalibr: bool = False) -> list[Path]:
    """Write the requested kinds for every analysed run into ``out_dir``; the paths."""
    bad = [w for w in what if w not in KINDS]
    if bad:
        raise ConfigError(f"--what: {bad[0]!r} is not allowed (allowed: {', '.join(KINDS)})")
    if fmt not in FORMATS:
        raise ConfigError(f"--format: {fmt!r} is not allowed (allowed: {', '.join(FORMATS)})")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"{out_dir}: cannot create output directory ({exc.strerror})") from None
    written: list[Path] = []
    good = [r for r in runs if r.ok]
    if "metrics" in what:
        written.append(_write(out_dir / "metrics.csv", metrics_csv_text(good)))
    for r in good:
        key = run_key(r)
        for kind in ("adev", "psd", "samples"):
            if kind not in what:
                continue
            if fmt == "netcdf":
                written.append(_netcdf(out_dir / f"{key}.{kind}.nc", r, kind))
                continue
            curves = ({"samples": samples_curve(r)} if kind == "samples" else
                      {n: r.curves[n] for n in curve_names(r, kind)})
            if fmt == "npz":
                written.append(_npz(out_dir / f"{key}.{kind}.npz", curves))
            else:
                written += [_write(out_dir / f"{key}.{name}.csv", curve_csv_text(c))
                            for name, c in curves.items()]
        if kalibr:
            fit = r.curves.get("fit_ieee952")
            rate = r.metrics.get("update_rate") or r.metrics.get("frame_rate")
            if fit is None or not rate:
                raise ConfigError(f"run {r.index} {r.run_id}: no IEEE 952 fit, no imu.yaml")
            text = kalibr_yaml(_FitView(_terms_from_attrs(fit.attrs), fit.attrs), float(rate))
            written.append(_write(out_dir / f"{key}.imu.yaml", text))
    return written
