"""A run file as an xarray Dataset: samples (g and LSB) on a ``time`` coordinate from the MCU
counters, the raw bytes, the run's settings and provenance as attributes (docs/api.md).

Used by ``benchctl.open_run`` and by ``benchctl export --what samples --format netcdf``.
Every attribute is netCDF-safe (bool as 0/1, missing as ``""``), so the Dataset can be
written with ``to_netcdf`` as it is. xarray is imported when :func:`run_dataset` is called.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from benchctl.acquire.runfile import RunData
from benchctl.report.compute.provenance import NOT_HARDWARE, bench_kind
from benchctl.report.tools.netcdf import nc_attrs

if TYPE_CHECKING:
    import xarray


@dataclass(frozen=True)
class FrameTiming:
    """How the samples are timed: ``period_s`` (s per frame, None: unknown), its counter
    resolution ``resolution_s`` (s per frame: one MCU tick over the stream's frames; None
    when the period is not from the counters), ``source`` (``mcu_counters``, ``prediction``
    or ``none``) and ``text`` (where it came from, in words)."""

    period_s: float | None
    resolution_s: float | None
    source: str
    text: str


def _num(value: Any) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        return math.nan
    return out if math.isfinite(out) else math.nan


def frame_timing(run: RunData) -> FrameTiming:
    """The frame period of the measured stream: TICKS / (TICKHZ x FRAMES) from its END line
    when the counters are there and consistent (exact to ±1 tick over the stream, i.e. ±1 /
    (TICKHZ x FRAMES) s per frame; the MCU clock's own error not included), else the bench
    profile's predicted frame period, else none."""
    dev = run.device
    ticks, hz, frames = _num(dev.get("mcu_ticks")), _num(dev.get("tick_hz")), _num(
        dev.get("frames_sent"))
    consistent = str(dev.get("counters_consistent", "unknown"))
    if ticks > 0 and hz > 0 and frames > 0 and consistent != "no":
        return FrameTiming(
            ticks / (hz * frames), 1.0 / (hz * frames), "mcu_counters",
            f"frame period = TICKS / (TICKHZ x FRAMES) = {int(ticks)} / ({hz:g} x "
            f"{int(frames)}) from the END line of the measured stream (/device mcu_ticks, "
            "tick_hz, frames_sent); exact to one MCU tick over the stream, the MCU clock's "
            "own error not included")
    why = ("the MCU counters disagree with STAT? (counters_consistent = no)"
           if consistent == "no" else "the run has no MCU counters (no END line)")
    period = _num(run.prediction.get("frame_period_s"))
    if period > 0:
        return FrameTiming(period, None, "prediction",
                           f"frame period predicted by the bench profile (/prediction "
                           f"frame_period_s): {why}")
    return FrameTiming(None, None, "none", f"no time coordinate: {why} and no prediction")


def run_attrs(run: RunData) -> dict[str, Any]:
    """The Dataset attributes: identity, settings, device read-back and provenance."""
    spec = run.spec.model_dump(exclude={"capture"})
    capture = {f"capture_{k}": v for k, v in run.spec.capture.model_dump().items()}
    sample = {k: run.sample_attrs.get(k) for k in ("lsb_per_g", "g_per_lsb", "range_g",
                                                   "full_res", "resolution_bits",
                                                   "nominal_odr_hz")}
    bench = run.bench
    url = bench.resolved_url()
    kind = bench_kind(url, str(run.identity.get("board", "") or ""))
    rb = run.readback
    a = run.attrs
    out: dict[str, Any] = {
        "title": f"benchctl run {run.index} {run.run_id} of campaign {run.spec.campaign}",
        "status": run.status, "error": run.error or "",
        **spec, **capture, **sample,
        "achieved_baud": rb.get("achieved_baud"), "achieved_spi_hz": rb.get("achieved_spi_hz"),
        "readback_verified": rb.get("verified"),
        "frames_requested": run.device.get("frames_requested"),
        "frames_sent": run.device.get("frames_sent"), "mcu_ticks": run.device.get("mcu_ticks"),
        "tick_hz": run.device.get("tick_hz"),
        "mcu_frame_rate_hz": run.device.get("mcu_frame_rate_hz"),
        "counters_consistent": run.device.get("counters_consistent"),
        "frames_decoded": run.decoder.get("frames"),
        "sync_losses": run.decoder.get("sync_losses"),
        "bench_name": bench.name, "bench_url": bench.port.url, "bench_resolved_url": url,
        "bench_kind": kind,
        "simulated": int(kind in NOT_HARDWARE),
        **{f"idn_{k}": run.identity.get(k, "") for k in ("firmware", "version", "build",
                                                         "board", "devid")},
        "capture_start_utc": a.get("start_utc", ""), "capture_end_utc": a.get("end_utc", ""),
        "stream_start_utc": a.get("stream_start_utc", ""),
        "campaign_name": run.campaign.get("name", ""),
        "campaign_path": run.campaign.get("path", ""),
        "campaign_sha256": run.campaign.get("sha256", ""),
        "benchctl_version": a.get("version_benchctl", ""),
        "benchctl_commit": a.get("version_benchctl_commit", ""),
        **{f"metadata_{k}": v for k, v in run.metadata.items()},
        "host": a.get("host", ""), "platform": a.get("platform", ""),
        "run_file": str(run.path),
    }
    return nc_attrs(out)


def _time_caveat(run: RunData, n: int) -> str:
    sent = _num(run.device.get("frames_sent"))
    if not sent > 0 or sent == n:
        return ""
    return (f"{int(sent)} frames sent, {n} samples decoded: samples after a gap (byte loss, "
            "CRC errors) are timed early by the frames missing before them")


def run_dataset(run: RunData, *, raw: bool = True, samples: np.ndarray | None = None
                ) -> xarray.Dataset:
    """The run as a Dataset (docs/api.md): ``acceleration`` (g) and ``samples`` (LSB) on
    ``time`` (s from the first decoded frame, on the MCU time base: :func:`frame_timing`),
    ``raw`` (the received stream bytes, dimension ``byte``) unless ``raw`` is False; attributes
    :func:`run_attrs` plus ``time_source`` and ``frame_period_s``. ``samples`` replaces the
    stored ones (e.g. those re-decoded from the raw bytes)."""
    import xarray as xr

    lsb = np.asarray(run.samples if samples is None else samples, dtype=np.int16)
    g_per_lsb = float(run.sample_attrs["g_per_lsb"])
    timing = frame_timing(run)
    axis = run.spec.axis
    coords: dict[str, Any] = {}
    if timing.period_s is not None:
        t_attrs = {"units": "s", "long_name": "time from the first decoded frame",
                   "axis": "T", "frame_period_s": timing.period_s, "source": timing.text}
        if timing.resolution_s is not None:
            t_attrs["frame_period_resolution_s"] = timing.resolution_s
        caveat = _time_caveat(run, lsb.size)
        if caveat:
            t_attrs["caveat"] = caveat
        coords["time"] = ("time", np.arange(lsb.size) * timing.period_s, t_attrs)
    data: dict[str, Any] = {
        "acceleration": ("time", lsb * g_per_lsb,
                         {"units": "g", "long_name": f"acceleration along {axis}",
                          "g_per_lsb": g_per_lsb,
                          "scale": "nominal sensitivity (samples x g_per_lsb)"}),
        "samples": ("time", lsb, {"units": "LSB", "long_name": f"ADXL346 DATA{axis.upper()} "
                                  "output word as decoded (two's complement)"}),
    }
    if raw:
        data["raw"] = ("byte", np.frombuffer(run.raw, dtype=np.uint8),
                       {"units": "byte", "long_name": "stream payload bytes as received",
                        "frame_format": run.frame_format})
    ds = xr.Dataset(data, coords=coords)
    ds.attrs.update(run_attrs(run))
    ds.attrs.update(nc_attrs({"time_source": timing.source, "time_text": timing.text}))
    for key, value in (("frame_period_s", timing.period_s),
                       ("frame_period_resolution_s", timing.resolution_s)):
        if value is not None:
            ds.attrs[key] = value
    return ds
