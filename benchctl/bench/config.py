"""Bench configuration (configs/*.yaml): *where* the device is and the bench's physics.

A bench config names a pyserial port URL (``/dev/ttyUSB0``, ``rfc2217://host:port``,
``socket://host:port``, ``hwgrep://…`` or ``sim://…``) or a labgrid place
(``port: {labgrid: {place: …, coordinator: host:port}}``, :class:`LabgridPort`; its ``url`` is
then the pseudo-URL ``labgrid://host:port/place``) with its serial parameters, and a
*profile*: the clocks and bit times that the planner, the simulator and the report use to
predict frame rates, update rates and beats (see :mod:`benchctl.bench.timing`), and the
disturbance each read cycle couples into the sensor (``coupling``; off unless configured).

``simulator:`` is an opaque section that only the simulated device reads (through the
``sim://?config=…`` URL); nothing outside :mod:`benchctl.sim` interprets it.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any, Literal
from urllib.parse import parse_qs, urlsplit

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    field_validator,
    model_serializer,
    model_validator,
)

#: Bounds of the port's timeouts (docs/automation.md, *Bounds*): one serial read or write waits
#: at most a minute, a labgrid coordinator reply at most 10 minutes.
MAX_PORT_TIMEOUT_S = 60.0
MAX_LABGRID_TIMEOUT_S = 600.0
#: Longest bench name (like campaign names: letters, digits, '.', '_', '-').
BENCH_NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class PerAxis(_Strict):
    """A value per sensor axis (in the unit of the field that holds it, e.g. g or LSB)."""

    x: float
    y: float
    z: float

    def get(self, axis: str) -> float:
        return float(getattr(self, axis))


class McuProfile(_Strict):
    """STM32F103 timing as the PC sees it. Clocks in Hz, bit counts in UART bit times."""

    usart_clock_hz: float = Field(72e6, gt=0, description="USART1 kernel clock (APB2), Hz")
    spi_clock_source_hz: float = Field(72e6, gt=0, description="SPI1 kernel clock (APB2), Hz")
    byte_bits: float = Field(10.0, gt=0, description="bit times of one 8N1 character")
    tc_idle_bits: float = Field(
        1.1, ge=0, description="extra idle bit times per byte while waiting for TC (pacing tc)"
    )
    b2b_idle_bits: float = Field(
        0.0, ge=0, description="extra idle bit times per byte with back-to-back TX (pacing b2b)"
    )
    spi_overlaps_tx: bool = Field(
        True, description="the SPI read of the next sample overlaps the last byte's transmission"
    )
    spi_cs_gap_s: float = Field(
        1.0e-6, ge=0, description="chip-select high time + software overhead per SPI transaction, s"
    )
    sensor_check_interval_s: float = Field(
        0.04, ge=0, le=1.0, description="the firmware re-reads DEVID and three configuration "
        "registers in one frame slot at least this often during a stream, s (0: no such check)"
    )
    tick_hz: float = Field(1e6, gt=0, description="MCU time base reported in STAT?/END, ticks/s")
    default_baud: int = Field(115200, gt=0, description="USART baud after reset/fallback")
    baud_confirm_timeout_s: float = Field(
        2.0, gt=0, le=60, description="a baud switch reverts unless a valid command arrives "
        "within this, s (<= 60)"
    )


class SensorProfile(_Strict):
    """ADXL346 as mounted on this bench."""

    odr_clock_factor: float = Field(
        1.0, gt=0.5, lt=1.5, description="true update rate / nominal ODR (e.g. 0.972 = 2.8 % slow)"
    )


#: Anchor of a coupling pulse within one read cycle (stream frame): the start of the frame's SPI
#: sample read, or the start of its first (0xCC), second (DATAx0) or third (DATAx1) USART byte.
CouplingEvent = Literal["spi_read", "byte0", "byte1", "byte2"]
#: How the sensor sees a coupling pulse: ``point`` = its value at the update instant (bypasses
#: the output averaging), ``averaged`` = its mean over the update period before the update.
CouplingMode = Literal["point", "averaged"]


class CouplingPulse(_Strict):
    """A disturbance each MCU read cycle couples into the sensor's analog path.

    In every stream frame the pulse starts ``offset_s`` after ``event`` and lasts
    ``duration_s``; while it lasts it adds ``amplitude_ug`` (µg, signed, per axis) to the
    acceleration the sensor converts. A pulse with all amplitudes 0 is off.
    """

    event: CouplingEvent = Field(
        "spi_read", description="anchor in the read cycle: spi_read, byte0, byte1 or byte2"
    )
    offset_s: float = Field(0.0, ge=0, description="pulse start after the anchor's start, s")
    duration_s: float = Field(16e-6, gt=0, description="pulse length, s")
    amplitude_ug: PerAxis = Field(
        PerAxis(x=0.0, y=0.0, z=0.0), description="pulse height per axis, µg (0 = off)"
    )
    mode: CouplingMode = Field(
        "point", description="point: sampled at the update instant; averaged: mean over the "
        "update period before it"
    )

    @property
    def enabled(self) -> bool:
        """Whether the pulse disturbs any axis (some amplitude is not 0)."""
        a = self.amplitude_ug
        return any(v != 0.0 for v in (a.x, a.y, a.z))


class CouplingProfile(_Strict):
    """Read-synchronous interference: pulses coupled into the sensor by each stream frame."""

    pulses: tuple[CouplingPulse, ...] = Field(
        (), description="pulses per read cycle (none: no interference)"
    )

    @property
    def enabled(self) -> bool:
        """Whether any pulse disturbs any axis."""
        return any(p.enabled for p in self.pulses)


class Profile(_Strict):
    """Physics of a bench: used by plan, simulator and report alike."""

    mcu: McuProfile = McuProfile()
    sensor: SensorProfile = SensorProfile()
    coupling: CouplingProfile = CouplingProfile()


class LabgridPort(_Strict):
    """A labgrid place whose ``NetworkSerialPort`` (an exporter's ser2net, RFC 2217) is the
    bench's port. ``benchctl run`` acquires the place for the campaign and releases it at the
    end (:mod:`benchctl.bench.labgrid.places`, docs/automation.md "Benches in a labgrid lab")."""

    place: str = Field(..., min_length=1, pattern=r"^[^/?#\s\x00-\x1f\x7f]+$",
                       description="labgrid place name")
    coordinator: str | None = Field(
        None, min_length=1, description="labgrid coordinator host[:port]; default: "
        "$LG_COORDINATOR, else 127.0.0.1:20408 (as labgrid-client)"
    )
    resource: str | None = Field(
        None, min_length=1, description="which NetworkSerialPort of the place (its match's "
        "rename or the resource name), needed only when the place has several"
    )
    timeout_s: float = Field(
        10.0, gt=0, le=MAX_LABGRID_TIMEOUT_S, description="longest wait for a coordinator reply "
        "and for the exporter to start ser2net after an acquisition, s (<= 600)"
    )

    def url(self, coordinator: str | None = None) -> str:
        """``labgrid://<coordinator>/<place>[?resource=…]`` (*coordinator* overrides the
        configured one; none: ``labgrid:///<place>``)."""
        query = f"?resource={self.resource}" if self.resource else ""
        return f"labgrid://{coordinator or self.coordinator or ''}/{self.place}{query}"


#: labgrid's default coordinator port (``labgrid-client`` appends it to a bare host).
LABGRID_DEFAULT_PORT = 20408


def coordinator_address(configured: str | None) -> str:
    """``host:port`` of the labgrid coordinator: *configured*, else ``$LG_COORDINATOR``, else
    labgrid's default ``127.0.0.1:20408``; a bare host gets the default port."""
    addr = (configured or os.environ.get("LG_COORDINATOR") or "127.0.0.1").strip()
    _, sep, port = addr.rpartition(":")
    if not sep or not port.isdigit():
        addr = f"{addr}:{LABGRID_DEFAULT_PORT}"
    return addr


def labgrid_from_url(url: str) -> dict[str, Any]:
    """``labgrid://[host:port]/place[?resource=name]`` as the fields of a LabgridPort."""
    parts = urlsplit(url)
    out: dict[str, Any] = {"place": parts.path.strip("/")}
    if parts.netloc:
        out["coordinator"] = parts.netloc
    resource = parse_qs(parts.query).get("resource")
    if resource:
        out["resource"] = resource[0]
    return out


class PortConfig(_Strict):
    """*Where*: a pyserial URL (or a labgrid place) and its parameters."""

    url: str = Field(
        "sim://", description="pyserial URL; '{config_dir}' expands to this file's folder"
    )
    labgrid: LabgridPort | None = Field(
        None, description="a labgrid place instead of a URL (url is then labgrid://…)"
    )
    baudrate: int | None = Field(
        None, gt=0, description="host baud at open, bit/s; default: the profile's default_baud"
    )
    timeout_s: float = Field(1.0, gt=0, le=MAX_PORT_TIMEOUT_S,
                             description="read timeout of one serial read, s (<= 60)")
    write_timeout_s: float = Field(1.0, gt=0, le=MAX_PORT_TIMEOUT_S,
                                   description="write timeout, s (<= 60)")

    @field_validator("url")
    @classmethod
    def _url_text(cls, url: str) -> str:
        if any(ord(c) < 0x20 or ord(c) == 0x7F for c in url):
            raise ValueError("must not contain NUL, newlines or other control characters")
        return url

    @model_validator(mode="before")
    @classmethod
    def _labgrid_url(cls, data: Any) -> Any:
        """``labgrid:`` alone derives ``url``; a ``labgrid://`` url alone derives ``labgrid``."""
        if not isinstance(data, dict):
            return data
        lg = data.get("labgrid")
        if isinstance(lg, LabgridPort) and "url" not in data:
            return {**data, "url": lg.url()}
        if isinstance(lg, dict) and "url" not in data and isinstance(lg.get("place"), str):
            return {**data, "url": LabgridPort.model_construct(
                place=lg["place"], coordinator=lg.get("coordinator"),
                resource=lg.get("resource")).url()}
        url = data.get("url")
        if lg is None and isinstance(url, str) and url.lower().startswith("labgrid:"):
            return {**data, "labgrid": labgrid_from_url(url)}
        return data

    @model_validator(mode="after")
    def _one_port(self) -> PortConfig:
        if self.labgrid is not None and self.url != self.labgrid.url():
            raise ValueError(f"give either url or labgrid, not both (the url of this labgrid "
                             f"place is {self.labgrid.url()})")
        return self

    @model_serializer(mode="wrap")
    def _dump(self, handler: Any) -> Any:
        """Leave ``labgrid`` out when unset, so configs without it dump (and hash) as before."""
        out = handler(self)
        if isinstance(out, dict) and out.get("labgrid") is None:
            out.pop("labgrid", None)
        return out


class BenchConfig(_Strict):
    """A bench: port + profile (+ an opaque simulator section)."""

    name: str = Field("sim", description="bench name (letters, digits, . _ -; 1-64 characters, "
                      "starting with a letter or digit; used in file names and locks)")
    description: str = ""
    port: PortConfig = PortConfig()
    profile: Profile = Profile()
    simulator: dict[str, Any] | None = Field(
        None, description="read only by the simulated device (sim://?config=…)"
    )
    source: str | None = Field(None, exclude=True, description="file the config came from")

    @model_validator(mode="before")
    @classmethod
    def _built_in_sim_profile(cls, data: Any) -> Any:
        """A bench on the built-in simulator (``sim://`` without ``config=``) that states no
        ``profile:`` gets that device's profile (:data:`SIM_DEFAULT_PROFILE`), so that plan
        and analysis predict what the device does; other benches default to the nominal
        :class:`Profile`."""
        if not isinstance(data, dict) or "profile" in data:
            return data
        port = data.get("port", {})
        if isinstance(port, PortConfig):
            url, lab = port.url, port.labgrid
        elif isinstance(port, dict):
            url, lab = port.get("url", "sim://"), port.get("labgrid")
        else:
            return data
        if lab is None and isinstance(url, str) and url.startswith("sim://") \
                and "config=" not in url:
            return {**data, "profile": SIM_DEFAULT_PROFILE}
        return data

    @field_validator("name")
    @classmethod
    def _check_name(cls, name: str) -> str:
        if not BENCH_NAME_PATTERN.fullmatch(name):
            raise ValueError(
                f"{name[:70]!r} is not a valid bench name (allowed: letters, digits, "
                "'.', '_', '-'; 1-64 characters, starting with a letter or digit)"
            )
        return name

    def resolved_url(self) -> str:
        """The port URL with ``{config_dir}`` replaced by the config file's folder; for a
        labgrid place ``labgrid://<coordinator>/<place>`` with the coordinator in effect
        (the config's, else ``$LG_COORDINATOR``, else labgrid's default)."""
        if self.port.labgrid is not None:
            lg = self.port.labgrid
            return lg.url(coordinator_address(lg.coordinator))
        folder = str(Path(self.source).resolve().parent) if self.source else "."
        return self.port.url.replace("{config_dir}", folder)

    def host_baud(self) -> int:
        """Host baud at open (before any baud switch), bit/s."""
        return self.port.baudrate or self.profile.mcu.default_baud


#: The built-in simulated bench's profile (identical to configs/sim.yaml): the paper bench.
SIM_DEFAULT_PROFILE = Profile(
    mcu=McuProfile(
        usart_clock_hz=72e6,
        spi_clock_source_hz=72e6,
        byte_bits=10.0,
        tc_idle_bits=1.1,
        b2b_idle_bits=0.0,
        spi_overlaps_tx=True,
        spi_cs_gap_s=1.0e-6,
        tick_hz=1e6,
        default_baud=115200,
        baud_confirm_timeout_s=2.0,
    ),
    sensor=SensorProfile(odr_clock_factor=0.972),
    # the working hypothesis of docs/simulator.md: the SPI read point-sampled on every axis
    coupling=CouplingProfile(
        pulses=(
            CouplingPulse(
                event="spi_read",
                offset_s=0.0,
                duration_s=16e-6,
                amplitude_ug=PerAxis(x=15000.0, y=15000.0, z=15000.0),
                mode="point",
            ),
        )
    ),
)

#: The bench of a campaign without ``bench:``: the built-in simulator (``sim://``) and its profile.
DEFAULT_BENCH = BenchConfig(profile=SIM_DEFAULT_PROFILE)

Pacing = Literal["tc", "b2b"]
