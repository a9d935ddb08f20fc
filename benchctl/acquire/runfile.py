"""Reading a run file back (layout: docs/data-format.md).

Reading is lazy: :class:`RunData` loads metadata eagerly and samples/raw only when asked;
:meth:`RunData.open_samples` yields the h5py dataset. A file that is not a complete, readable
benchctl run file raises :class:`benchctl.errors.ConfigError` with one line naming it.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from pydantic import ValidationError

from benchctl.acquire.store import FORMAT, FORMAT_VERSION, PARTIAL_SUFFIX
from benchctl.bench.config import BenchConfig, PortConfig, Profile
from benchctl.bench.frames import decode
from benchctl.campaign.spec import RunSpec
from benchctl.errors import ConfigError

# --------------------------------------------------------------------------- read


#: HDF5 dimension-scale bookkeeping (``store.attach_dimension``; netCDF-4), not metadata
_SCALE_ATTRS = frozenset({"DIMENSION_LIST", "REFERENCE_LIST", "CLASS", "NAME",
                          "_Netcdf4Dimid", "_Netcdf4Coordinates"})


def _attrs(obj: h5py.HLObject) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in obj.attrs.items():
        if key in _SCALE_ATTRS:
            continue
        if isinstance(value, bytes):
            value = value.decode("utf-8")
        elif isinstance(value, np.generic):
            value = value.item()
        out[key] = value
    return out


@dataclass
class RunData:
    """A run file as read back. Metadata is loaded eagerly; samples/raw lazily on access."""

    path: Path
    attrs: dict[str, Any]
    spec: RunSpec
    sample_attrs: dict[str, Any]
    decoder: dict[str, Any]
    device: dict[str, Any]
    stat_before: dict[str, Any]
    stat_after: dict[str, Any]
    identity: dict[str, Any]
    readback: dict[str, Any]
    prediction: dict[str, Any]
    campaign: dict[str, Any]
    campaign_yaml: str
    bench: BenchConfig
    extra: dict[str, Any]
    n_samples: int
    n_raw_bytes: int
    #: the experiment's metadata (``/metadata`` attributes: key -> text or number; {} in a
    #: file written before it existed)
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def status(self) -> str:
        return str(self.attrs["status"])

    @property
    def run_id(self) -> str:
        return self.spec.run_id

    @property
    def index(self) -> int:
        return self.spec.index

    @property
    def error(self) -> str | None:
        return self.attrs.get("error") or None

    @cached_property
    def samples(self) -> np.ndarray:
        """All samples (int16, LSB) loaded into memory."""
        with self.open_samples() as ds:
            return ds[...]

    @cached_property
    def raw(self) -> bytes:
        """The raw received payload bytes."""
        with _open(self.path) as f:
            return f["raw/bytes"][...].tobytes()

    @cached_property
    def chunk_times_s(self) -> np.ndarray:
        with _open(self.path) as f:
            return f["host/chunk_times_s"][...]

    @cached_property
    def chunk_end_offsets(self) -> np.ndarray:
        with _open(self.path) as f:
            return f["host/chunk_end_offsets"][...]

    @contextlib.contextmanager
    def open_samples(self) -> Iterator[h5py.Dataset]:
        """The samples as an h5py dataset (lazy slicing, e.g. ``ds[i:j]``) while open."""
        with _open(self.path) as f:
            yield f["samples"]

    def samples_g(self) -> np.ndarray:
        """Samples converted to g (nominal scale g_per_lsb)."""
        return self.samples.astype(np.float64) * float(self.sample_attrs["g_per_lsb"])

    @property
    def frame_format(self) -> str:
        """The stream frame format of the run (``paper`` or ``checked``)."""
        return self.spec.frame_format

    def redecode(self) -> np.ndarray:
        """Decode the stored raw bytes again in the run's frame format (must equal
        ``samples``)."""
        return decode(self.raw, self.frame_format)[0]


@contextlib.contextmanager
def _open(path: Path) -> Iterator[h5py.File]:
    try:
        f = h5py.File(path, "r")
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: not a readable HDF5 run file ({_short(exc)})") from exc
    try:
        yield f
    finally:
        f.close()


def _short(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text[:160] or type(exc).__name__


#: Deflate cannot compress better than ~1032:1, so a dataset claiming more bytes than this
#: ratio times its stored bytes is crafted or damaged (and reading it would exhaust memory).
MAX_DEFLATE_RATIO = 1100
#: Slack for tiny datasets (metadata-sized), bytes.
_SIZE_SLACK = 64 << 10
_STATUSES = ("complete", "failed", "aborted")
#: name -> (dtype kind+size) of the datasets read.
_DATASETS = {"raw/bytes": "u1", "samples": "i2", "host/chunk_times_s": "f8",
             "host/chunk_end_offsets": "i8"}


def _dataset(path: Path, f: h5py.File, name: str, file_size: int) -> h5py.Dataset:
    """A 1-D dataset of the expected dtype whose size its stored bytes can back."""
    ds = f[name]
    want = np.dtype(_DATASETS[name])
    if not isinstance(ds, h5py.Dataset) or ds.ndim != 1 or (ds.dtype.kind, ds.dtype.itemsize) != (
            want.kind, want.itemsize):
        raise ConfigError(f"{path}: {name} is not a 1-D {_DATASETS[name]} dataset "
                          "(crafted or damaged file)")
    logical = int(ds.shape[0]) * ds.dtype.itemsize
    stored = min(int(ds.id.get_storage_size()), file_size)
    ratio = MAX_DEFLATE_RATIO if ds.compression is not None else 1
    if logical > stored * ratio + _SIZE_SLACK:
        raise ConfigError(f"{path}: {name} claims {ds.shape[0]} elements but the file stores "
                          f"only {stored} bytes of it (crafted or damaged file)")
    return ds


def _text(value: Any, what: str) -> str:
    if isinstance(value, bytes):
        value = value.decode("utf-8")
    if not isinstance(value, str):
        raise ValueError(f"{what} is not text ({type(value).__name__})")
    return value


def _campaign_text(f: h5py.File) -> str:
    ds = f["campaign/yaml"]
    if not isinstance(ds, h5py.Dataset) or ds.shape != () or h5py.check_string_dtype(
            ds.dtype) is None:
        raise ValueError("campaign/yaml is not a text dataset")
    return _text(ds[()], "campaign/yaml")


def read_run(path: Path) -> RunData:
    """Read a run file's metadata. Raises ConfigError (one line) for foreign/corrupt files.

    Never raises anything else for a bad file: bit rot (checksum errors), invalid UTF-8, wrong
    types or shapes, missing parts and datasets larger than their stored bytes can hold are
    all reported as ``<path>: corrupt benchctl run file (<reason>)``.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: run file not found")
    try:
        with _open(path) as f:
            return _read(path, f)
    except ConfigError:
        raise
    except Exception as exc:  # h5py/numpy/pydantic/json on a damaged or crafted file
        raise ConfigError(f"{path}: corrupt benchctl run file ({_short(exc)})") from None


def _stored_bench(text: str) -> BenchConfig:
    """The bench recorded in a run file. One written before a rule was added (bench name
    pattern, port timeout bounds) is kept as recorded, its profile still validated."""
    try:
        return BenchConfig.model_validate_json(text)
    except ValidationError:
        data = json.loads(text)
        if not isinstance(data, dict):
            raise
        port = data.get("port") if isinstance(data.get("port"), dict) else {}
        return BenchConfig.model_construct(
            name=str(data.get("name", "sim")), description=str(data.get("description", "")),
            port=PortConfig.model_construct(**{k: v for k, v in port.items()
                                               if k in PortConfig.model_fields}),
            profile=Profile.model_validate(data.get("profile", {})),
            simulator=data.get("simulator"))


def _read(path: Path, f: h5py.File) -> RunData:
    attrs = _attrs(f)
    fmt = attrs.get("format")
    if fmt != FORMAT:
        raise ConfigError(f"{path}: not a benchctl run file (format={fmt!r}, expected {FORMAT!r})")
    ver = attrs.get("format_version")
    if not isinstance(ver, int) or not 1 <= ver <= FORMAT_VERSION:
        raise ConfigError(
            f"{path}: format_version {ver!r} not supported (allowed 1..{FORMAT_VERSION})"
        )
    if not attrs.get("write_complete"):
        raise ConfigError(f"{path}: incomplete run file (write_complete missing)")
    status = attrs.get("status")
    if status not in _STATUSES:
        raise ConfigError(f"{path}: corrupt benchctl run file (status {status!r}, allowed: "
                          f"{', '.join(_STATUSES)})")
    attrs["error"] = _text(attrs.get("error", ""), "error")
    size = path.stat().st_size
    big = {name: _dataset(path, f, name, size) for name in _DATASETS}
    spec = RunSpec.model_validate_json(_text(f["spec"].attrs["json"], "spec json"))
    bench = _stored_bench(_text(f["bench"].attrs["json"], "bench json"))
    extra = json.loads(_text(f["context"].attrs["extra_json"], "extra_json"))
    if not isinstance(extra, dict):
        raise ValueError("extra_json is not a JSON object")
    dev = f["device"]
    data = RunData(
        path=path,
        attrs=attrs,
        spec=spec,
        sample_attrs=_attrs(big["samples"]),
        decoder=_attrs(f["decoder"]),
        device=_attrs(dev),
        stat_before=_attrs(dev["stat_before"]),
        stat_after=_attrs(dev["stat_after"]),
        identity=_attrs(dev["identity"]),
        readback=_attrs(dev["readback"]),
        prediction=_attrs(f["prediction"]),
        campaign=_attrs(f["campaign"]),
        campaign_yaml=_campaign_text(f),
        bench=bench,
        extra=extra,
        n_samples=int(big["samples"].shape[0]),
        n_raw_bytes=int(big["raw/bytes"].shape[0]),
        metadata=_attrs(f["metadata"]) if "metadata" in f else {},
    )
    # Touch the last chunk of each big dataset: a truncated file fails here.
    for ds in (big["samples"], big["raw/bytes"]):
        if ds.shape[0]:
            ds[ds.shape[0] - 1]
    return data


def run_file_is_complete(path: Path) -> bool:
    """True only for a fully written run file at its final name (never a ``.partial``)."""
    path = Path(path)
    if path.name.endswith(PARTIAL_SUFFIX) or not path.is_file():
        return False
    try:
        read_run(path)
    except ConfigError:
        return False
    return True
