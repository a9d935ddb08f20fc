"""Every curve the report plots, as data: extraction from analysis results and the curves file.

A :class:`Curve` is a table of equal-length columns, each with a unit, plus scalar attributes.
Per run the report keeps (full resolution, never reduced):

==============  ==========================================================================
name            columns (unit)
==============  ==========================================================================
``adev``        tau_s (s), adev_g, ci_low_g, ci_high_g (g), edf, n_terms, alpha (1)
``psd``         f_hz (Hz), asd_ug_rthz (µg/√Hz), psd_g2_hz (g²/Hz)
``fit_ieee952`` tau_s (s), adev_g (g): the IEEE 952 model, only over its fit range
``fit_bench``   tau_s (s), adev_g (g): the bench polynomial a1…a5, only over its fit range
``torn_psd``    f_hz (Hz), psd_per_hz (1/Hz): spectrum of the torn-event train
==============  ==========================================================================

Runs analysed both ways (torn reads repaired and raw) also have ``adev_raw``, ``psd_raw``,
``fit_ieee952_raw``, ``fit_bench_raw``. Each noise-reduction filter ``i`` of the analysis
settings adds ``adev_filter<i>``, ``psd_filter<i>``, ``fit_ieee952_filter<i>`` (columns as
above) and its measured response ``step_filter<i>`` (t_s (s), response (1)) and
``transfer_filter<i>`` (f_hz (Hz), gain, asd_ratio (1), group_delay_s (s)), each with the
attribute ``filter`` = its label. The curves file (``curves.h5`` beside report.json) holds
``/runs/<index>_<run_id>/<curve>/<column>`` datasets with ``units`` (CF) and ``unit``
attributes, the first column an HDF5 dimension scale of the others (a netCDF coordinate), the
curve's attributes on its group, and the run's settings as JSON on the run group.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from benchctl.report.files import temp_path

CURVES_FORMAT = "benchctl-curves"
CURVES_VERSION = 1


@dataclass
class Curve:
    """Equal-length columns (name -> array) with ``units`` (name -> unit) and ``attrs``."""

    columns: dict[str, np.ndarray]
    units: dict[str, str]
    attrs: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        sizes = {np.asarray(v).shape[0] for v in self.columns.values()}
        if len(sizes) > 1:
            raise ValueError(f"curve columns differ in length: {sorted(sizes)}")


def adev_curve(av: Any) -> Curve:
    """The Allan deviation of an :class:`benchctl.analysis.allan.deviation.AllanResult`."""
    return Curve(
        columns={"tau_s": av.tau_s, "adev_g": av.adev_g, "ci_low_g": av.ci_low_g,
                 "ci_high_g": av.ci_high_g, "edf": av.edf,
                 "n_terms": np.asarray(av.n_terms, dtype=np.int64),
                 "alpha": np.asarray(av.alpha, dtype=np.int64)},
        units={"tau_s": "s", "adev_g": "g", "ci_low_g": "g", "ci_high_g": "g", "edf": "1",
               "n_terms": "1", "alpha": "1"},
        attrs={"confidence": float(av.confidence), "fs_hz": float(av.fs_hz),
               "n_samples": int(av.n_samples), "grid": str(av.grid),
               "estimator": "overlapping Allan deviation"},
    )


def psd_curve(psd: Any) -> Curve:
    """A one-sided Welch PSD (:class:`benchctl.analysis.spectrum.welch.Psd`, samples in g)."""
    return Curve(
        columns={"f_hz": psd.freq_hz, "asd_ug_rthz": psd.asd_ug_rthz(),
                 "psd_g2_hz": psd.psd_g2_hz},
        units={"f_hz": "Hz", "asd_ug_rthz": "µg/√Hz", "psd_g2_hz": "g²/Hz"},
        attrs={"fs_hz": float(psd.fs_hz), "nperseg": int(psd.nperseg),
               "noverlap": int(psd.noverlap), "n_segments": int(psd.n_segments),
               "resolution_hz": float(psd.resolution_hz), "window": psd.window,
               "detrend": psd.detrend, "one_sided": True},
    )


def _in_range(tau: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return tau[(tau >= lo * (1 - 1e-12)) & (tau <= hi * (1 + 1e-12))]


def ieee952_curve(fit: Any, tau_s: np.ndarray) -> Curve:
    """The IEEE 952 model ADEV (g) over the τ of ``tau_s`` inside the fit range only."""
    tau = _in_range(np.asarray(tau_s, dtype=float), fit.tau_min_s, fit.tau_max_s)
    attrs: dict[str, Any] = {"tau_min_s": float(fit.tau_min_s), "tau_max_s": float(fit.tau_max_s),
                             "chi2_per_dof": float(fit.chi2_per_dof),
                             "model_adequate": bool(fit.model_adequate),
                             "n_points": int(fit.n_points),
                             "systematic_floor": float(fit.systematic_floor)}
    for name, t in fit.terms.items():
        attrs[f"{name}_unit"] = t.unit
        attrs[f"{name}_supported"] = bool(t.supported)
        for key in ("value", "low", "high", "upper_bound"):
            v = getattr(t, key)
            if v is not None:
                attrs[f"{name}_{key}"] = float(v)
    return Curve(columns={"tau_s": tau, "adev_g": np.sqrt(fit.model_avar_g2(tau))},
                 units={"tau_s": "s", "adev_g": "g"}, attrs=attrs)


def bench_curve(fit: Any, tau_s: np.ndarray) -> Curve:
    """The bench polynomial σ(τ) = Σ a_i τ^(i-3) (g) inside its fit range only."""
    tau = _in_range(np.asarray(tau_s, dtype=float), fit.tau_min_s, fit.tau_max_s)
    attrs = {k: float(getattr(fit, k)) for k in
             ("a1_g_s2", "a2_g_s", "a3_g", "a4_g_per_s", "a5_g_per_s2", "rms_residual_g",
              "tau_min_s", "tau_max_s")}
    return Curve(columns={"tau_s": tau, "adev_g": fit.model_adev_g(tau)},
                 units={"tau_s": "s", "adev_g": "g"}, attrs=attrs)


def recording_curves(rec: Any, suffix: str = "") -> dict[str, Curve]:
    """Curves of one :class:`benchctl.analysis.pipeline.RecordingAnalysis`."""
    out = {f"adev{suffix}": adev_curve(rec.allan), f"psd{suffix}": psd_curve(rec.psd)}
    if rec.fit is not None:
        out[f"fit_ieee952{suffix}"] = ieee952_curve(rec.fit, rec.allan.tau_s)
    if rec.bench_fit is not None:
        out[f"fit_bench{suffix}"] = bench_curve(rec.bench_fit, rec.allan.tau_s)
    if not suffix:  # filters are applied to the analysed record only
        out.update(filter_curves(rec))
    return out


def filter_curves(rec: Any) -> dict[str, Curve]:
    """Per filter ``i`` of a ``RecordingAnalysis``: ``adev_filter<i>``, ``psd_filter<i>``,
    ``fit_ieee952_filter<i>`` (its fit range only) and, when measured, ``step_filter<i>`` and
    ``transfer_filter<i>`` (:func:`response_curves`); attribute ``filter`` = its label."""
    out: dict[str, Curve] = {}
    for i, fa in enumerate(getattr(rec, "filtered", ())):
        a = fa.analysis
        curves = {"adev": adev_curve(a.allan), "psd": psd_curve(a.psd)}
        if a.fit is not None:
            curves["fit_ieee952"] = ieee952_curve(a.fit, a.allan.tau_s)
        if getattr(fa, "response", None) is not None:
            curves.update(response_curves(fa.response))
        for kind, curve in curves.items():
            curve.attrs["filter"] = fa.label
            out[f"{kind}_filter{i}"] = curve
    return out


def response_curves(resp: Any) -> dict[str, Curve]:
    """A :class:`benchctl.analysis.filters.FilterResponse` as two curves (its arrays as
    measured, at most 2048 points each, picked by index — never smoothed): ``step``
    (t_s from the step edge, response = output change / step) and ``transfer`` (f_hz,
    gain = |H|, asd_ratio = √(P_yy/P_xx), group_delay_s). Its scalars (None left out) are
    attributes of both."""
    attrs: dict[str, Any] = {}
    for key in ("rate_hz", "causal", "lti", "method", "n_samples", "input_white_g_rthz",
                "input_random_walk_g_rts", "step_g", "bandwidth_3db_hz", "noise_bandwidth_hz",
                "delay_s", "step_delay_s", "rise_time_s", "tau_unchanged_s"):
        v = getattr(resp, key)
        if v is not None:
            attrs[key] = v
    step = Curve(columns={"t_s": resp.step_t_s, "response": resp.step_response},
                 units={"t_s": "s", "response": "1"}, attrs=dict(attrs))
    transfer = Curve(columns={"f_hz": resp.freq_hz, "gain": resp.gain,
                              "asd_ratio": resp.asd_ratio, "group_delay_s": resp.group_delay_s},
                     units={"f_hz": "Hz", "gain": "1", "asd_ratio": "1", "group_delay_s": "s"},
                     attrs=dict(attrs))
    return {"step": step, "transfer": transfer}


def run_curves(ra: Any) -> dict[str, Curve]:
    """Curves of a :class:`benchctl.analysis.pipeline.RunAnalysis`: the analysed record, the
    raw record when it was analysed too, and the torn-event spectrum when it was computed."""
    out = recording_curves(ra.recording)
    raw = getattr(ra, "recording_raw", None)
    if raw is not None:
        out.update(recording_curves(raw, "_raw"))
    if ra.torn_psd is not None:
        t = ra.torn_psd
        out["torn_psd"] = Curve(
            columns={"f_hz": t.freq_hz, "psd_per_hz": t.psd_g2_hz},
            units={"f_hz": "Hz", "psd_per_hz": "1/Hz"},
            attrs={"fs_hz": float(t.fs_hz), "nperseg": int(t.nperseg),
                   "resolution_hz": float(t.resolution_hz),
                   "signal": "0/1 train marking torn samples"})
    return out


# --------------------------------------------------------------------------- files


def _attr(value: Any) -> Any:
    if isinstance(value, bool | int | float | str | np.generic):
        return value
    return json.dumps(value, default=str)


def write_curves(path: Path, runs: list[tuple[str, dict[str, Any], dict[str, Curve]]],
                 attrs: dict[str, Any]) -> Path:
    """Write the curves file atomically: ``runs`` = (key, settings, curves) per run."""
    path = Path(path)
    tmp = temp_path(path)  # unique per writer: two reports of one directory never collide
    try:
        with h5py.File(tmp, "w") as f:
            f.attrs["format"] = CURVES_FORMAT
            f.attrs["format_version"] = CURVES_VERSION
            for k, v in attrs.items():
                f.attrs[k] = _attr(v)
            top = f.create_group("runs")
            for key, settings, curves in runs:
                g = top.create_group(key)
                g.attrs["settings_json"] = json.dumps(settings, default=str)
                for name, c in curves.items():
                    cg = g.create_group(name)
                    for k, v in c.attrs.items():
                        cg.attrs[k] = _attr(v)
                    scale = None
                    for col, arr in c.columns.items():
                        ds = cg.create_dataset(col, data=np.asarray(arr))
                        ds.attrs["unit"] = ds.attrs["units"] = c.units[col]  # old, CF
                        if scale is None:  # the first column is the others' dimension
                            ds.make_scale(col)
                            scale = ds
                        else:
                            ds.dims[0].attach_scale(scale)
            f.flush()
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def read_curves(path: Path) -> dict[str, dict[str, Curve]]:
    """Read a curves file back: run key -> curve name -> Curve."""
    out: dict[str, dict[str, Curve]] = {}
    with h5py.File(path, "r") as f:
        if f.attrs.get("format") != CURVES_FORMAT:
            raise ValueError(f"{path}: not a benchctl curves file")
        for key, g in f["runs"].items():
            out[key] = {
                name: Curve(columns={c: ds[()] for c, ds in cg.items()},
                            units={c: str(ds.attrs["unit"]) for c, ds in cg.items()},
                            attrs=dict(cg.attrs))
                for name, cg in g.items()
            }
    return out


def curves_to_json(curves: dict[str, Curve]) -> dict[str, Any]:
    """Curves as JSON-ready data: name -> {units, attrs, columns (lists)} (full resolution)."""
    return {name: {"units": dict(c.units), "attrs": dict(c.attrs),
                   "columns": {k: np.asarray(v).tolist() for k, v in c.columns.items()}}
            for name, c in curves.items()}


def curve_csv_text(curve: Curve) -> str:
    """One curve as CSV: a header ``column [unit]`` and full float precision."""
    cols = list(curve.columns)
    lines = [",".join(f"{c} [{curve.units[c]}]" for c in cols)]
    data = [np.asarray(curve.columns[c]) for c in cols]
    for i in range(data[0].shape[0] if data else 0):
        lines.append(",".join(repr(float(d[i])) if d.dtype.kind == "f" else str(d[i])
                              for d in data))
    return "\n".join(lines) + "\n"
