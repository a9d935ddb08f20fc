"""``benchctl.open_run`` and ``benchctl.open_curves``: a run file and a report's curves.h5 as
xarray Datasets (docs/api.md).

Both read with h5py through benchctl's own readers, so run files and curves files written
before they had CF ``units`` and HDF5 dimension scales open the same way.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import TYPE_CHECKING

from benchctl.acquire.runfile import read_run
from benchctl.errors import ConfigError
from benchctl.report.compute.curves import read_curves
from benchctl.report.tools.netcdf import curves_dataset, flat_settings
from benchctl.report.tools.run_dataset import run_dataset

if TYPE_CHECKING:
    import xarray

#: the curves file's name in a report directory
CURVES_FILE = "curves.h5"


def open_run(path: str | os.PathLike[str], *, raw: bool = True) -> xarray.Dataset:
    """A run file (``runs/<index>_<run_id>.h5``) as an in-memory Dataset.

    Variables: ``acceleration`` (float64, g: samples x the nominal g_per_lsb), ``samples``
    (int16, LSB, as stored), both on dimension ``time`` whose coordinate (s) starts at the
    first decoded frame and steps by the frame period TICKS / (TICKHZ x FRAMES) of the MCU
    counters (attributes ``time_source``, ``frame_period_s``, ``frame_period_resolution_s``
    say where it came from); ``raw`` (uint8, the received stream bytes, dimension ``byte``)
    unless ``raw=False``. Attributes: the run's settings, device read-back and provenance
    (docs/api.md lists them). Memory: 18 bytes per sample (time, g,
    LSB) plus the raw bytes (3 or 5 per frame).

    Raises :class:`benchctl.errors.ConfigError` (one line naming the file) for a file that is
    not a readable benchctl run file.
    """
    return run_dataset(read_run(Path(path)), raw=raw)


def _curves_path(path: str | os.PathLike[str]) -> Path:
    p = Path(path)
    if p.is_dir():
        p = p / CURVES_FILE
    if not p.is_file():
        raise ConfigError(f"{p}: no curves file (run `benchctl report` on the results "
                          "directory first)")
    return p


def _run_settings(path: Path) -> dict[str, dict]:
    import h5py

    with h5py.File(path, "r") as f:
        return {key: json.loads(g.attrs.get("settings_json", "{}"))
                for key, g in f["runs"].items()}


def open_curves(path: str | os.PathLike[str]) -> dict[str, xarray.Dataset]:
    """A report's curves (its directory, or the ``curves.h5`` in it): run id -> Dataset.

    Each run's Dataset holds every curve the report drew: the Allan deviation on ``tau_s``
    (``adev_g`` with ``adev_ci_low_g`` / ``adev_ci_high_g``, ``adev_edf``, ``adev_alpha``,
    ``adev_n_terms``), the PSD on ``f_hz`` (``psd_asd_ug_rthz``, ``psd_g2_hz``), the fitted
    model curves on ``tau_s`` with NaN outside their fit range (``fit_ieee952_adev_g``,
    ``fit_bench_adev_g``), and the raw, torn-event and filter curves when the report has
    them (naming: :mod:`benchctl.report.tools.netcdf`). Attributes: ``index``, ``run_id``
    and the run's settings.
    """
    p = _curves_path(path)
    try:
        curves = read_curves(p)
        settings = _run_settings(p)
    except (OSError, KeyError, ValueError) as exc:
        raise ConfigError(f"{p}: not a readable benchctl curves file "
                          f"({' '.join(str(exc).split())[:160]})") from None
    out: dict[str, xarray.Dataset] = {}
    for key, run_curves in curves.items():
        index, _, run_id = key.partition("_")
        attrs = {"index": int(index) if index.isdigit() else index, "run_id": run_id,
                 **flat_settings(settings.get(key, {}))}
        out[run_id] = curves_dataset(run_curves, attrs)
    return out

