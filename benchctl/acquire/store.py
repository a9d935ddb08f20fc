"""One run -> one HDF5 file (layout: docs/data-format.md), written atomically.

Atomicity: the file is written as ``.<name>.partial`` in the target directory, flushed and
fsync'd, renamed over the final name with os.replace, and the directory is fsync'd. HDF5
writes through :class:`benchctl.acquire.space.SpillFile` (a full disk is an exception, not a
crash). A crash leaves at most a ``.partial`` file, which
:func:`benchctl.acquire.runfile.run_file_is_complete` rejects. Reading back:
:mod:`benchctl.acquire.runfile`.

Memory: the record's raw bytes and samples are written slice by slice (``WRITE_SLICE``
elements at a time) into chunked, gzip-compressed datasets, so writing adds no second copy of
the arrays. A 12-hour 3200 Hz run (138 M samples) holds ~414 MB of raw bytes plus ~276 MB of
int16 samples in the RunRecord; the file is smaller (compressed).
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import platform
import socket
import subprocess
import sys
from dataclasses import dataclass, field
from datetime import datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from benchctl.acquire.capture import RunRecord
from benchctl.acquire.space import DiskFull, SpillFile
from benchctl.bench import adxl346
from benchctl.bench.config import BenchConfig
from benchctl.bench.frames import frame_bytes

FORMAT = "benchctl-run"
FORMAT_VERSION = 1
PARTIAL_SUFFIX = ".partial"
#: Dataset chunk length (elements): 256 K samples = 512 KiB int16, 768 KiB raw.
CHUNK = 1 << 18
WRITE_SLICE = 1 << 22
COMPRESSION = "gzip"
COMPRESSION_LEVEL = 1  # deflate level: 1 is ~2x faster than 4 for ~3 % more bytes
#: NAME netCDF-4 gives a dimension scale that is not a variable (netCDF-C and h5netcdf, so
#: xarray, read such a dataset as a named dimension; it is never written, so holds no bytes)
NETCDF_BARE_DIMENSION = "This is a netCDF dimension but not a netCDF variable."


@dataclass
class RunContext:
    """Where a run came from (written next to the data)."""

    campaign_name: str
    campaign_path: str | None
    campaign_text: str
    campaign_sha256: str
    bench: BenchConfig
    extra: dict[str, Any] = field(default_factory=dict)
    #: the experiment's metadata (campaign ``metadata:`` + ``run --md``): key -> text or number
    metadata: dict[str, str | int | float] = field(default_factory=dict)

# --------------------------------------------------------------------------- write


def partial_path(path: Path) -> Path:
    """Temporary name used while writing ``path``: ``.<name>.partial`` in the same folder."""
    return path.with_name(f".{path.name}{PARTIAL_SUFFIX}")


def write_run(path: Path, record: RunRecord, context: RunContext) -> Path:
    """Write one run file atomically; returns ``path``. Removes the partial file on error.

    HDF5 writes through :class:`benchctl.acquire.space.SpillFile`, so a full disk never reaches
    HDF5: :class:`benchctl.acquire.space.DiskFull` (an OSError, ENOSPC) is raised instead.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = partial_path(path)
    with contextlib.suppress(FileNotFoundError):
        tmp.unlink()  # a .partial of this name left by a killed writer
    try:
        fh = SpillFile(tmp)
        try:
            with h5py.File(fh, "w", libver="latest") as f:
                _write_contents(f, record, context)
                f.attrs["write_complete"] = True
                f.flush()
            if fh.error is not None:
                raise DiskFull(str(fh.error.strerror or fh.error))
            os.fsync(fh.fileno())
        finally:
            fh.close()
        os.replace(tmp, path)
        _fsync_dir(path.parent)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    return path


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _iso(t: datetime | None) -> str:
    return "" if t is None else t.isoformat().replace("+00:00", "Z")


@functools.cache
def _versions() -> dict[str, str]:
    """Software versions (looked up once per process: importlib.metadata is slow)."""
    out = {"python": platform.python_version()}
    for dist in ("benchctl", "numpy", "h5py", "pyserial"):
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:
            out[dist] = "unknown"
    out["hdf5"] = h5py.version.hdf5_version
    commit = source_commit()
    if commit is not None:
        out["benchctl_commit"] = commit
    return out


@functools.cache
def source_commit() -> str | None:
    """The git commit benchctl runs from (12 hex digits, ``+dirty`` when the tracked files
    have uncommitted changes) when it runs from a git checkout and git is installed; None
    otherwise (an installed wheel, no git, not a repository, git failing or taking > 5 s)."""
    root = Path(__file__).resolve().parents[2]
    if not (root / ".git").exists() or not (root / "pyproject.toml").is_file():
        return None
    try:
        done = subprocess.run(
            ["git", "-C", str(root), "describe", "--always", "--abbrev=12", "--exclude=*",
             "--dirty=+dirty"], capture_output=True, text=True, timeout=5, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    text = done.stdout.strip()
    return text if done.returncode == 0 and text else None


@functools.cache
def _platform() -> str:
    return platform.platform()


def _set_attrs(obj: h5py.HLObject, values: dict[str, Any]) -> None:
    for key, value in values.items():
        if isinstance(value, str) and "\x00" in value:  # a reply byte damaged into NUL
            value = value.replace("\x00", "\\x00")  # HDF5 strings cannot hold NUL
        obj.attrs[key] = "" if value is None else value


def attach_dimension(group: h5py.Group, name: str, *datasets: h5py.Dataset) -> h5py.Dataset:
    """Give the 1-D ``datasets`` (equal length) the named dimension ``name``: an HDF5
    dimension scale in ``group`` without data (netCDF-4's bare dimension), so netCDF readers
    (xarray with h5netcdf) see ``name`` instead of placeholder dimensions."""
    n = int(datasets[0].shape[0])
    dim = group.create_dataset(name, shape=(n,), dtype="f4")
    dim.make_scale(f"{NETCDF_BARE_DIMENSION}{n:10d}")
    for ds in datasets:
        ds.dims[0].attach_scale(dim)
    return dim


def _chunked(
    group: h5py.Group, name: str, data: np.ndarray, dtype: str, *, shuffle: bool
) -> h5py.Dataset:
    n = int(data.size)
    ds = group.create_dataset(
        name,
        shape=(n,),
        maxshape=(None,),
        dtype=dtype,
        chunks=(min(CHUNK, max(1, n)),),
        compression=COMPRESSION,
        compression_opts=COMPRESSION_LEVEL,
        shuffle=shuffle,
    )
    for start in range(0, n, WRITE_SLICE):
        ds[start : start + WRITE_SLICE] = data[start : start + WRITE_SLICE]
    return ds


def _write_contents(f: h5py.File, record: RunRecord, context: RunContext) -> None:
    spec = record.spec
    versions = _versions()
    _set_attrs(
        f,
        {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "status": record.status,
            "error": record.error,
            "error_type": record.error_type,
            "retryable": record.retryable,
            "run_id": spec.run_id,
            "campaign": spec.campaign,
            "index": spec.index,
            "repeat": spec.repeat,
            "start_utc": _iso(record.start_utc),
            "end_utc": _iso(record.end_utc),
            "stream_start_utc": _iso(record.stream_start_utc),
            "host": socket.gethostname(),
            "platform": _platform(),
            "python_executable": sys.executable,
            **{f"version_{k}": v for k, v in versions.items()},
        },
    )
    # raw bytes exactly as received between "OK STREAM n" and END
    raw = np.frombuffer(record.raw, dtype=np.uint8)
    g_raw = f.create_group("raw")
    ds = _chunked(g_raw, "bytes", raw, "u1", shuffle=False)
    _set_attrs(ds, {"unit": "byte", "units": "byte",
                    "description": "measured stream payload as received"})
    attach_dimension(g_raw, "byte", ds)
    # samples
    lsb_per_g = adxl346.lsb_per_g(spec.range_g, spec.full_res)
    ds = _chunked(f, "samples", record.samples.astype(np.int16, copy=False), "i2", shuffle=True)
    _set_attrs(
        ds,
        {
            "unit": "LSB",
            "units": "LSB",
            "lsb_per_g": lsb_per_g,
            "g_per_lsb": 1.0 / lsb_per_g,
            "axis": spec.axis,
            "range_g": spec.range_g,
            "full_res": spec.full_res,
            "nominal_odr_hz": adxl346.nominal_odr_hz(spec.odr_hz),
            "odr_hz": spec.odr_hz,
            "resolution_bits": adxl346.resolution_bits(spec.range_g, spec.full_res),
        },
    )
    attach_dimension(f, "sample", ds)
    # decoder statistics
    g_dec = f.create_group("decoder")
    _set_attrs(g_dec, {k: (-1 if v is None else v) for k, v in record.decoder.as_dict().items()})
    g_dec.attrs["lock_frames"] = 3
    g_dec.attrs["frame_format"] = spec.frame_format
    g_dec.attrs["frame_bytes"] = frame_bytes(spec.frame_format)
    # device counters
    g_dev = f.create_group("device")
    end = record.end
    _set_attrs(
        g_dev,
        {
            "frames_requested": record.frames_requested,
            "frames_sent": -1 if end is None else end.frames,
            "mcu_ticks": -1 if end is None else end.ticks,
            "tick_hz": -1 if end is None else end.tick_hz,
            "end_status": "" if end is None else end.status,
            "mcu_frame_rate_hz": np.nan if record.mcu_frame_rate_hz is None
            else record.mcu_frame_rate_hz,
            "payload_bits_per_s": np.nan if record.payload_bits_per_s is None
            else record.payload_bits_per_s,
            "settle_frames_requested": record.settle_frames_requested,
            "settle_bytes": record.settle_bytes,
            "settle_frames_sent": -1 if record.settle_end is None else record.settle_end.frames,
            "counters_consistent": "unknown" if record.counters_consistent is None
            else ("yes" if record.counters_consistent else "no"),
        },
    )
    _set_attrs(g_dev.create_group("stat_before"), record.stat_before)
    _set_attrs(g_dev.create_group("stat_after"), record.stat_after)
    g_id = g_dev.create_group("identity")
    if record.identity is not None:
        ident = record.identity
        _set_attrs(
            g_id,
            {
                "firmware": ident.firmware,
                "version": ident.version,
                "build": ident.build,
                "board": ident.board,
                "devid": ident.devid,
            },
        )
    g_rb = g_dev.create_group("readback")
    if record.readback is not None:
        rb = record.readback
        _set_attrs(g_rb, {f"reg_0x{a:02X}": v for a, v in rb.registers.items()})
        _set_attrs(g_rb, {f"expected_reg_0x{a:02X}": v for a, v in rb.expected_registers.items()})
        _set_attrs(g_rb, {f"conf_{k}": v for k, v in rb.conf.items()})
        _set_attrs(
            g_rb,
            {
                "achieved_baud": rb.achieved_baud,
                "brr": rb.brr,
                "achieved_spi_hz": rb.achieved_spi_hz,
                "verified": rb.ok,
                "mismatches": json.dumps(rb.mismatches),
                "replies_json": json.dumps(rb.replies),
            },
        )
        if rb.notes:
            _set_attrs(g_rb, {"notes_json": json.dumps(rb.notes)})
    # host timestamps of received chunks
    g_host = f.create_group("host")
    times = g_host.create_dataset("chunk_times_s", data=np.asarray(record.chunk_times_s, "f8"))
    _set_attrs(times, {"unit": "s", "units": "s",
                       "reference": "time.monotonic() at the STREAM command"})
    ds = g_host.create_dataset("chunk_end_offsets", data=np.asarray(record.chunk_end_offsets, "i8"))
    _set_attrs(ds, {"unit": "byte", "units": "byte",
                    "description": "payload bytes received up to each chunk"})
    if times.shape == ds.shape:
        attach_dimension(g_host, "chunk", times, ds)
    # prediction from the bench profile
    g_pred = f.create_group("prediction")
    if record.prediction is not None:
        _set_attrs(
            g_pred,
            {k: (np.nan if v is None else v) for k, v in vars(record.prediction).items()},
        )
    # run spec
    g_spec = f.create_group("spec")
    g_spec.attrs["json"] = spec.model_dump_json()
    _set_attrs(g_spec, {k: v for k, v in spec.model_dump(exclude={"capture"}).items()})
    _set_attrs(
        g_spec,
        {
            f"capture_{k}": (np.nan if v is None else v)
            for k, v in spec.capture.model_dump().items()
        },
    )
    # campaign, bench, context
    g_camp = f.create_group("campaign")
    _set_attrs(
        g_camp,
        {
            "name": context.campaign_name,
            "path": context.campaign_path or "",
            "sha256": context.campaign_sha256,
        },
    )
    g_camp.create_dataset("yaml", data=context.campaign_text, dtype=h5py.string_dtype())
    g_bench = f.create_group("bench")
    _set_attrs(
        g_bench,
        {
            "name": context.bench.name,
            "url": context.bench.port.url,
            "resolved_url": context.bench.resolved_url(),
            "source": context.bench.source or "",
            "json": context.bench.model_dump_json(),
        },
    )
    f.create_group("context").attrs["extra_json"] = json.dumps(context.extra, default=str)
    _set_attrs(f.create_group("metadata", track_order=True), dict(context.metadata))  # in order
