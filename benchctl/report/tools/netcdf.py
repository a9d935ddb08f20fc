"""Curves as xarray Datasets (a named dimension per coordinate, CF ``units``) and netCDF files.

Used by ``benchctl export --format netcdf`` and by the Python API (``benchctl.open_curves``,
docs/api.md). xarray is imported when a function here is called, never at import time.

A curve's coordinate is its ``tau_s``, ``f_hz`` or ``t_s`` column (else its first column).
Curves of one run share a dimension when their coordinates are equal (``adev`` and
``adev_raw``), and a fit's curve, whose τ are a subset of the ADEV's, is put on the ADEV's τ
with NaN outside its fit range; any other coordinate gets a dimension of its own,
``<curve>_<column>`` (e.g. ``torn_psd_f_hz`` when the torn-event spectrum's frequencies are
not the PSD's). A variable is named ``<curve>_<column>``, or only
``<column>`` when that already starts with ``<curve>_`` (``adev_g``, ``psd_g2_hz``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from benchctl.errors import ConfigError
from benchctl.report.compute.curves import Curve

if TYPE_CHECKING:
    import xarray

#: columns that are a curve's coordinate, in order of preference
COORDINATES = ("tau_s", "f_hz", "t_s")
#: curves placed first, so that the others are matched against their coordinates
BASE_CURVES = ("adev", "psd")


def nc_attr(value: Any) -> Any:
    """An attribute value netCDF can hold: bool -> 0/1, None -> "", NaN kept, containers and
    anything else -> JSON text."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool):
        return int(value)
    if value is None:
        return ""
    if isinstance(value, int | float | str):
        return value
    if isinstance(value, np.ndarray) and value.dtype.kind in "iuf" and value.ndim == 1:
        return value
    return json.dumps(value, default=str, ensure_ascii=False)


def nc_attrs(values: Mapping[str, Any]) -> dict[str, Any]:
    """:func:`nc_attr` of every value."""
    return {str(k): nc_attr(v) for k, v in values.items()}


def flat_settings(settings: Mapping[str, Any]) -> dict[str, Any]:
    """Run settings with a nested block (``capture``) as ``<block>_<key>``."""
    out: dict[str, Any] = {}
    for key, value in settings.items():
        if isinstance(value, Mapping):
            out.update({f"{key}_{k}": v for k, v in value.items()})
        else:
            out[key] = value
    return out


def coordinate_of(curve: Curve) -> str:
    """The curve's coordinate column (:data:`COORDINATES`, else its first column)."""
    return next((c for c in COORDINATES if c in curve.columns), next(iter(curve.columns)))


def variable_name(curve: str, column: str) -> str:
    """``<curve>_<column>``, or ``<column>`` when it already starts with ``<curve>_``."""
    return column if column.startswith(f"{curve}_") else f"{curve}_{column}"


def _ordered(curves: Mapping[str, Curve]) -> list[str]:
    return [n for n in BASE_CURVES if n in curves] + [n for n in curves if n not in BASE_CURVES]


def curves_dataset(curves: Mapping[str, Curve], attrs: Mapping[str, Any] | None = None
                   ) -> xarray.Dataset:
    """The curves of one run as one Dataset (module docstring: dimensions and names); each
    variable has ``units`` and its curve's attributes (plus ``curve`` = its name)."""
    import xarray as xr

    coords: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    data: dict[str, Any] = {}
    for name in _ordered(curves):
        c = curves[name]
        key = coordinate_of(c)
        x = np.asarray(c.columns[key], dtype=float)
        dim, where = key, None
        if key in coords and not np.array_equal(coords[key], x):
            known = coords[key]
            hit = np.flatnonzero(np.isin(known, x))
            if hit.size == x.size and np.array_equal(known[hit], x):
                where = hit  # a subset of the known coordinate (a fit's range)
            else:
                dim = f"{name}_{key}"
        if dim not in coords:
            coords[dim] = x
            units[dim] = c.units.get(key, "")
        extra = nc_attrs({**c.attrs, "curve": name})
        if where is not None:
            extra["note"] = (f"NaN outside the curve's own {key} range "
                             f"({x[0] if x.size else math.nan:g}…"
                             f"{x[-1] if x.size else math.nan:g} {units[dim]})")
        for col, arr in c.columns.items():
            if col == key:
                continue
            values = np.asarray(arr)
            if where is not None:
                full = np.full(coords[dim].size, np.nan)
                full[where] = values
                values = full
            data[variable_name(name, col)] = (dim, values, {"units": c.units.get(col, ""),
                                                             **extra})
    ds = xr.Dataset(data, coords={d: (d, v, {"units": units[d]}) for d, v in coords.items()})
    ds.attrs.update(nc_attrs(attrs or {}))
    return ds


def write_netcdf(ds: xarray.Dataset, path: Path) -> Path:
    """Write ``ds`` as a netCDF-4 file (h5netcdf); a one-line error when it cannot."""
    try:
        ds.to_netcdf(path, engine="h5netcdf")
    except (OSError, ValueError, TypeError) as exc:
        raise ConfigError(f"{path}: cannot write netCDF ({' '.join(str(exc).split())[:160]})"
                          ) from None
    return path
