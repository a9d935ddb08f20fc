"""Bench calibration measurements through the protocol only, and the calibrated bench config.

:func:`measure` holds the bench lock, checks with ``CONF?`` that the MCU runs on the clocks the
profile assumes (the HSI fallback shows as ``BAUD=115942 SPI=2000000``), then streams at the
settings of a :class:`CalibrationPlan` and keeps each stream's END counters (FRAMES, TICKS,
TICKHZ); the slow-ODR clock stream also keeps its samples. Every timing setting is streamed
twice (``frames // 4`` and ``frames``) so that constant start/end costs cancel in the period.
The fits are in :mod:`benchctl.analysis.calibration`; :func:`write_bench_config` writes the input
config with the ``profile:`` section replaced (other sections kept byte for byte).
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import serial
import yaml

from benchctl.bench import locking, timing
from benchctl.bench.config import BenchConfig, McuProfile, Profile
from benchctl.bench.device import Device
from benchctl.bench.protocol import EndLine, Identity, decode_frames
from benchctl.bench.session import DeviceError
from benchctl.bench.streaming import StreamResult
from benchctl.bench.transport import open_port
from benchctl.campaign.spec import CaptureSpec, RunSpec
from benchctl.campaign.validation import load_bench
from benchctl.errors import ConfigError, UserError

#: Host-side time per configuration (commands, read-back, baud switch), s (duration estimate).
STEP_OVERHEAD_S = 0.2


@dataclass(frozen=True)
class Step:
    """One setting to stream. ``role``: line / spi / check / clock; ``frames_short`` 0 = one
    stream only (clock). Baud bit/s and SPI Hz requested; ODR Hz nominal."""

    role: str
    pacing: str
    read_mode: str
    baud: int
    spi_hz: float
    odr_hz: float
    frames_short: int
    frames_long: int
    axis: str = "z"

    def spec(self) -> RunSpec:
        return RunSpec(run_id=f"calibrate-{self.role}", campaign="calibrate", index=0,
                       odr_hz=self.odr_hz, spi_hz=self.spi_hz, usart_baud=self.baud,
                       axis=self.axis, read_mode=self.read_mode, pacing=self.pacing,  # type: ignore[arg-type]
                       capture=CaptureSpec(frames=self.frames_long))

    def label(self) -> str:
        return (f"{self.role:5s} {self.pacing:3s} {self.read_mode:5s} {self.baud:>7d} baud "
                f"SPI {self.spi_hz / 1e6:g} MHz ODR {self.odr_hz:g} Hz")


@dataclass(frozen=True)
class CalibrationPlan:
    """What to stream (defaults ≈ 50 s on hardware). ``bauds``: line sweep per pacing at
    ``fast_spi_hz`` (SPI hidden); ``spi_baud`` with ``slow_spi_hz`` × pair/burst (+ pair/burst
    at ``spi_baud2``) for the SPI cost and overlap; ``checks`` held out; ``clock_*``: a slow-ODR
    stream of ``clock_updates`` sensor updates read at ``clock_baud`` (≥ 100 frames/update)."""

    bauds: tuple[int, ...] = (115200, 230400, 460800, 921600)
    pacings: tuple[str, ...] = ("tc", "b2b")
    fast_spi_hz: float = 4.5e6
    spi_baud: int = 921600
    spi_baud2: int | None = None  # default: spi_baud // 2
    slow_spi_hz: tuple[float, ...] = (1.125e6, 562500.0)
    check_spi_hz: tuple[float, ...] = (2.25e6, 562500.0)
    frames: int = 20000
    spi_frames: int = 5000
    timing_odr_hz: float = 3200.0
    clock_odr_hz: float = 25.0
    clock_baud: int = 115200
    clock_updates: int = 300
    axis: str = "z"

    def steps(self, profile: Profile) -> list[Step]:
        """The settings in streaming order (grouped by baud: few baud switches)."""
        odr, fast = self.timing_odr_hz, self.fast_spi_hz
        out = [Step("line", p, "burst", b, fast, odr, self.frames // 4, self.frames, self.axis)
               for b in self.bauds for p in self.pacings]
        sf = (self.spi_frames // 4, self.spi_frames)
        for spi in self.slow_spi_hz:
            out += [Step("spi", "tc", m, self.spi_baud, spi, odr, *sf, self.axis)
                    for m in ("pair", "burst")]
        baud2 = self.spi_baud2 or self.spi_baud // 2
        out += [Step("spi", "tc", m, baud2, min(self.slow_spi_hz), odr, *sf, self.axis)
                for m in ("pair", "burst")]
        out += [Step("check", "tc", "pair", self.spi_baud, self.check_spi_hz[0], odr, *sf,
                     self.axis)]
        if "b2b" in self.pacings:
            out += [Step("check", "b2b", "pair", self.spi_baud, s, odr, *sf, self.axis)
                    for s in self.check_spi_hz]
        pred = timing.predict(profile, self.clock_odr_hz, self.clock_baud, fast, "burst", "tc")
        n = math.ceil(self.clock_updates * pred.frame_rate_hz / pred.update_rate_hz)
        out.append(Step("clock", "tc", "burst", self.clock_baud, fast, self.clock_odr_hz, 0, n,
                        self.axis))
        return sorted(out, key=lambda s: (s.baud, s.role == "clock"))

    def validate(self, profile: Profile) -> list[Step]:
        """The steps, or ConfigError (exit 2) for settings the bench cannot reach."""
        if self.frames < 100 or self.spi_frames < 100 or self.clock_updates < 10:
            raise ConfigError("--frames/--spi-frames need >= 100 frames, --clock-updates >= 10")
        if len(set(self.bauds)) < 3:
            raise ConfigError("--bauds: need at least 3 different bauds for the line fit")
        if not self.slow_spi_hz or len(self.pacings) == 0:
            raise ConfigError("--slow-spi and --pacings must not be empty")
        try:
            steps = self.steps(profile)
            for s in steps:
                timing.predict(profile, s.odr_hz, s.baud, s.spi_hz, s.read_mode, s.pacing)  # type: ignore[arg-type]
        except (ValueError, KeyError) as exc:
            raise ConfigError(f"calibration settings: {exc}") from exc
        return steps

    def expected_duration_s(self, profile: Profile) -> float:
        """Expected wall time on hardware (s) from the old profile's frame rates."""
        total = 0.0
        for s in self.steps(profile):
            pred = timing.predict(profile, s.odr_hz, s.baud, s.spi_hz, s.read_mode, s.pacing)  # type: ignore[arg-type]
            wake = 1.1e-3 + 20 / 9 / s.odr_hz
            total += (s.frames_short + s.frames_long) / pred.frame_rate_hz + wake
            total += STEP_OVERHEAD_S
        return total


@dataclass
class StepResult:
    """One step's outcome: achieved settings (baud = usart clock / BRR, bit/s; SPI Hz) and the
    END lines of its streams; for the clock stream only: ``samples`` (int16 LSB) and the host's
    read times of its long stream (``chunk_times_s``, time.monotonic() offsets, s) with the
    payload byte count after each read (``chunk_end_offsets``)."""

    step: Step
    brr: int
    achieved_baud: float
    achieved_spi_hz: float
    short: EndLine | None
    long: EndLine
    samples: np.ndarray | None = None
    sync_losses: int = 0
    chunk_times_s: np.ndarray | None = None
    chunk_end_offsets: np.ndarray | None = None


@dataclass
class Measurement:
    """Everything :func:`measure` read from the bench. ``problem``: why nothing was streamed
    (e.g. the HSI clock is reported); ``conf``: ``CONF?`` after ``*RST``."""

    bench: BenchConfig
    identity: Identity | None = None
    conf: dict[str, str] = field(default_factory=dict)
    problem: str | None = None
    results: list[StepResult] = field(default_factory=list)
    wall_s: float = 0.0

    @property
    def tick_hz(self) -> float | None:
        """TICKHZ of the END lines (None before any stream)."""
        return float(self.results[0].long.tick_hz) if self.results else None


def clock_problem(conf: dict[str, str], mcu: McuProfile, host_baud: int) -> str | None:
    """Why ``CONF?`` (after ``*RST``) contradicts the profile's clocks, or None when its SPI
    (2.25 MHz default) and BAUD match what ``usart_clock_hz``/``spi_clock_source_hz`` give."""
    spi = round(timing.achieved_spi_hz(2.25e6, mcu.spi_clock_source_hz))
    baud = round(mcu.usart_clock_hz / timing.usart_brr(host_baud, mcu.usart_clock_hz))
    got = (conf.get("SPI"), conf.get("BAUD"))
    if got == (str(spi), str(baud)):
        return None
    return (f"CONF? reports SPI={got[0]} BAUD={got[1]}, the profile's clocks give SPI={spi} "
            f"BAUD={baud}: the MCU is not on the assumed clock (HSI fallback? HSE not started)")


def _stream(dev: Device, n: int, predicted_hz: float) -> StreamResult:
    res = dev.stream(n, deadline_s=4.0 * n / predicted_hz + 2.0 * dev.timeout_s + 2.0)
    if res.end.status != "DONE" or res.end.frames != n or res.end.ticks <= 0:
        raise DeviceError(f"stream of {n} frames ended {res.end}: not usable for calibration")
    return res


def _run_step(dev: Device, step: Step, profile: Profile) -> StepResult:
    rb = dev.configure(step.spec(), profile)
    rate = dev.frame_rate_hz or 1000.0
    short = _stream(dev, step.frames_short, rate).end if step.frames_short else None
    res = _stream(dev, step.frames_long, rate)
    out = StepResult(step, rb.brr, profile.mcu.usart_clock_hz / rb.brr, rb.achieved_spi_hz,
                     short, res.end)
    if step.role == "clock":
        dec = decode_frames(res.raw)
        out.samples, out.sync_losses = dec.samples, dec.stats.sync_losses
        out.chunk_times_s, out.chunk_end_offsets = res.chunk_times_s, res.chunk_end_offsets
    return out


def measure(
    bench: BenchConfig,
    plan: CalibrationPlan,
    *,
    progress: Callable[[int, int, Step, StepResult], None] | None = None,
    note: Callable[[str], None] | None = None,
) -> Measurement:
    """Lock the bench, check its clocks, stream every step of ``plan`` (see module docstring).

    Raises BenchUnavailable (exit 3) when the port, the lock or the device fails."""
    url = bench.resolved_url()
    out = Measurement(bench)
    t0 = time.monotonic()
    steps = plan.validate(bench.profile)
    with locking.acquire(url, bench.name) as lock:
        if note is not None and (msg := locking.stale_message(lock)):
            note(msg)
        ser = open_port(bench)
        default = bench.profile.mcu.default_baud
        dev = Device(ser, timeout_s=bench.port.timeout_s, profile=bench.profile)
        try:
            try:
                dev.sync()
            except DeviceError:
                dev.recover_baud([default])
            out.identity = dev.identify()
            dev.reset()
            out.conf = dev.conf()
            out.problem = clock_problem(out.conf, bench.profile.mcu, int(ser.baudrate))
            if out.problem is None:
                for i, step in enumerate(steps):
                    res = _run_step(dev, step, bench.profile)
                    out.results.append(res)
                    if progress is not None:
                        progress(i + 1, len(steps), step, res)
        except BaseException:
            with contextlib.suppress(UserError, serial.SerialException, OSError):
                dev.stop()  # a stream left running after a failure
            raise
        finally:
            with contextlib.suppress(UserError, serial.SerialException, OSError):
                if int(ser.baudrate) != default:
                    dev.set_baud(default)
            ser.close()
    out.wall_s = time.monotonic() - t0
    return out


# ----------------------------------------------------------------------------- writing


def yaml_scalar(value: object) -> str:
    """A YAML 1.1 scalar PyYAML reads back as the same type (floats to 10 digits)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        value = float(f"{value:.10g}")
    text = yaml.safe_dump(value, default_flow_style=True).strip()
    return text.removesuffix("...").strip()


def _block_end(lines: list[str], start: int, stop: int) -> int:
    """End (exclusive) of a block starting at ``start``, before ``stop``, dropping trailing
    blank lines and column-0 comments (they belong to what follows)."""
    while stop > start + 1 and (not lines[stop - 1].strip() or lines[stop - 1].startswith("#")):
        stop -= 1
    return stop


def profile_block(profile: Profile, comments: dict[str, str], header: list[str],
                  indent: int = 2, keep: dict[str, list[str]] | None = None) -> list[str]:
    """``profile:`` lines: mcu and sensor with one comment per field (``comments`` by dotted
    field name, e.g. ``mcu.tc_idle_bits``), then the ``keep`` children verbatim (else dumped)."""
    sp = " " * indent
    out = ["profile:", *(f"{sp}# {h}" for h in header)]
    for section in ("mcu", "sensor"):
        out.append(f"{sp}{section}:")
        for name, value in getattr(profile, section).model_dump().items():
            line = f"{sp * 2}{name}: {yaml_scalar(value)}"
            comment = comments.get(f"{section}.{name}", "kept from the input config")
            out.append(f"{line:<35s} # {comment}")
    keep = keep or {}
    dumped = profile.model_dump(mode="json", exclude={"mcu", "sensor"})
    for name, value in dumped.items():
        if name in keep:
            out += keep[name]
        else:
            text = yaml.safe_dump({name: value}, sort_keys=False, allow_unicode=True)
            out += [sp + ln for ln in text.splitlines()]
    return out


def replace_profile(text: str, profile: Profile, comments: dict[str, str], header: list[str],
                    *, config_dir: str = "") -> str:
    """``text`` (a bench config) with its ``profile:`` section replaced; other children of the
    old profile (``coupling``) kept verbatim. A non-empty ``config_dir`` replaces every
    ``{config_dir}`` of ``port.url`` (the output lives in another folder)."""
    root = yaml.compose(text)
    if root is None or not isinstance(root, yaml.MappingNode):
        raise ConfigError("bench config is not a mapping")
    if config_dir:
        for k, v in root.value:
            if k.value == "port" and isinstance(v, yaml.MappingNode):
                for uk, uv in v.value:
                    if uk.value == "url" and isinstance(uv, yaml.ScalarNode):
                        a, b = uv.start_mark.index, uv.end_mark.index
                        new = text[a:b].replace("{config_dir}", config_dir)
                        return replace_profile(text[:a] + new + text[b:], profile, comments,
                                               header)
    lines = text.splitlines()
    keys = root.value
    for i, (k, v) in enumerate(keys):
        if k.value != "profile":
            continue
        start = k.start_mark.line
        stop = _block_end(lines, start, keys[i + 1][0].start_mark.line if i + 1 < len(keys)
                          else len(lines))
        keep: dict[str, list[str]] = {}
        indent = 2
        if isinstance(v, yaml.MappingNode) and not v.flow_style and v.value:
            indent = v.value[0][0].start_mark.column
            kids = v.value
            for j, (ck, _) in enumerate(kids):
                end = kids[j + 1][0].start_mark.line if j + 1 < len(kids) else stop
                keep[ck.value] = lines[ck.start_mark.line:_block_end(lines, ck.start_mark.line,
                                                                       end)]
        block = profile_block(profile, comments, header, indent, keep)
        return "\n".join([*lines[:start], *block, *lines[stop:]]) + "\n"
    return text.rstrip("\n") + "\n" + "\n".join(profile_block(profile, comments, header)) + "\n"


def _close(a: object, b: object) -> bool:
    """Equal up to the 10 significant digits floats are written with."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_close(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_close(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float):
        return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-300)
    return a == b


def write_bench_config(bench: BenchConfig, dest: Path, profile: Profile,
                       comments: dict[str, str], header: list[str]) -> BenchConfig:
    """Write ``bench``'s source file with ``profile`` to ``dest`` (atomically, after checking
    that it loads as a bench config); returns the loaded new config. ConfigError on failure."""
    if bench.source is None:
        raise ConfigError("the bench config has no source file to rewrite")
    src = Path(bench.source)
    text = src.read_text(encoding="utf-8")
    here, there = src.resolve().parent, dest.resolve().parent
    rel = os.path.relpath(here, there)
    if rel == ".":
        anchor = ""
    elif os.path.commonpath([here, there]) == os.path.sep:  # unrelated folders: absolute
        anchor = str(here)
    else:
        anchor = "{config_dir}/" + rel.replace(os.sep, "/")
    new = replace_profile(text, profile, comments, header, config_dir=anchor)
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".yaml", dir=dest.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(new)
        loaded = load_bench(tmp)
        if not _close(loaded.profile.model_dump(), profile.model_dump()):
            raise ConfigError(f"{dest}: the written profile does not read back as measured")
        os.replace(tmp, dest)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return loaded.model_copy(update={"source": str(dest)})
