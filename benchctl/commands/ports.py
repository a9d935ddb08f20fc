"""`benchctl ports` (list serial ports, or with ``--labgrid`` the places — free, reserved or
acquired by whom — resources and reservations of a labgrid coordinator) and `benchctl probe`
(identify a device on a URL; a ``labgrid://`` place is locked and acquired for it like
``benchctl run`` does, and released after it, also after SIGINT/SIGTERM/SIGHUP)."""

from __future__ import annotations

import json
import sys
import threading
from pathlib import Path
from typing import Any

import typer
from serial.tools import list_ports

from benchctl.acquire.signals import Signals
from benchctl.bench.config import DEFAULT_BENCH, BenchConfig
from benchctl.bench.device import Device
from benchctl.bench.session import DeviceError
from benchctl.bench.transport import handler_packages, open_url
from benchctl.errors import BenchUnavailable, ConfigError

URL_NOTE = (
    "Bench configs take any pyserial URL: /dev/ttyUSB0 or COM3, rfc2217://host:port, "
    "socket://host:port, hwgrep://<regex> (first port whose description matches), loop://, "
    "and registered handlers ({handlers})."
)


def _registered_schemes() -> list[str]:
    """``scheme:// (package)`` for each ``protocol_<scheme>`` module of a registered package."""
    import importlib.util
    import pkgutil

    out = []
    for pkg in handler_packages():
        try:
            spec = importlib.util.find_spec(pkg)
        except (ImportError, ValueError):
            continue
        if spec is None or not spec.submodule_search_locations:
            continue
        for mod in pkgutil.iter_modules(spec.submodule_search_locations):
            if mod.name.startswith("protocol_"):
                out.append(f"{mod.name[len('protocol_'):]}:// ({pkg})")
    return out


def list_serial_ports() -> list[dict[str, str]]:
    """Serial ports of this host: device, description, hwid."""
    return [
        {"device": p.device, "description": p.description or "", "hwid": p.hwid or ""}
        for p in sorted(list_ports.comports(), key=lambda p: p.device)
    ]


def labgrid_listing(coordinator: str | None, timeout_s: float) -> dict[str, Any]:
    """Places (free / acquired by whom, since when, their serial ports) and resources of the
    coordinator (*coordinator*, else ``$LG_COORDINATOR``, else labgrid's default); reply
    timeout in s. BenchUnavailable (exit 3) without labgrid or a reachable coordinator."""
    from benchctl.bench.labgrid import identity, lab_listing

    address, places, resources, booked = lab_listing(coordinator, timeout_s)
    return {"coordinator": address, "you": identity(),
            "places": [p.as_dict() for p in places],
            "resources": [r.as_dict() for r in resources],
            "reservations": [r.as_dict() for r in booked]}


def _labgrid_lines(info: dict[str, Any]) -> list[str]:
    lines = [f"labgrid coordinator {info['coordinator']} (you are {info['you']})"]
    if not info["places"]:
        lines.append("no places (create one: labgrid-client -p NAME create; "
                     "labgrid-client -p NAME add-match EXPORTER/GROUP/NetworkSerialPort)")
    for p in info["places"]:
        r = p["reservation"]
        booked = f"reserved for {r['owner']} (reservation {r['token']}, {r['state']})" if r else ""
        state = (f"acquired by {p['acquired_by']} since {p['changed']}" if p["acquired_by"]
                 else booked or "free")
        if p["acquired_by"] and booked:
            state += f"; {booked}"
        if p["allowed"]:
            state += f"; allowed: {', '.join(p['allowed'])}"
        lines.append(f"place {p['place']}\t{state}" + (f"\t{p['comment']}" if p["comment"]
                                                       else ""))
        if p["tags"]:
            lines.append("  tags " + " ".join(f"{k}={v}" for k, v in p["tags"].items()))
        for s in p["serial_ports"]:
            if "resource" not in s:
                lines.append(f"  serial {s['name']}: exporter offline")
                continue
            url = s["url"] or "(served once the place is acquired)"
            lines.append(f"  serial {s['name']}: {s['resource']} {url} "
                         f"({s['serial'] or '?'} on exporter {s['exporter']})")
        if not p["serial_ports"]:
            lines.append(f"  no NetworkSerialPort matches ({', '.join(p['matches']) or 'none'})")
        if p["power"]:
            lines.append(f"  power {', '.join(p['power'])} (benchctl power-cycles it before a "
                         "retry)")
    for r in info["reservations"]:
        where = f" -> place {r['place']}" if r["place"] else ""
        tags = " ".join(f"{k}={v}" for k, v in r["filters"].items())
        lines.append(f"reservation {r['token']}\t{r['state']}\t{r['owner']}\t{tags}{where}")
    lines.append("resources:" if info["resources"] else "resources: none (no exporter)")
    for r in info["resources"]:
        held = f"acquired by place {r['acquired']}" if r["acquired"] else "not acquired"
        lines.append(f"  {r['resource']}\t{'available' if r['avail'] else 'unavailable'}\t"
                     f"{held}\t{r['url'] or '-'}")
    return lines


def probe(url: str, baud: int, timeout_s: float) -> dict[str, object]:
    """Open ``url`` at ``baud`` and ask ``*IDN?``, ``STAT?``, ``CONF?``.

    Raises BenchUnavailable (one line) when the port cannot be opened or nothing answers.
    """
    ser = open_url(url, baudrate=baud, timeout_s=timeout_s, write_timeout_s=timeout_s)
    try:
        dev = Device(ser, timeout_s=timeout_s)
        try:
            dev.sync()
            ident = dev.identify()
            stat = dev.stat()
            conf = dev.conf()
        except DeviceError as exc:
            raise BenchUnavailable(
                f"no benchctl device answers on {url} at {baud} baud: {exc}"
            ) from exc
    finally:
        ser.close()
    return {
        "url": url,
        "baud": baud,
        "identity": {
            "firmware": ident.firmware,
            "version": ident.version,
            "build": ident.build,
            "board": ident.board,
            "devid": f"0x{ident.devid:02X}",
            "sensor_ok": ident.sensor_ok,
        },
        "stat": stat,
        "conf": conf,
    }


def register(app: typer.Typer) -> None:
    """Register `ports` and `probe` on the app."""

    @app.command("ports")
    def ports_cmd(
        as_json: bool = typer.Option(False, "--json", help="machine-readable output"),
        labgrid: bool = typer.Option(False, "--labgrid", help="list the places (free / "
                                     "acquired by whom) and resources of a labgrid coordinator"),
        coordinator: str | None = typer.Option(
            None, "--coordinator", help="with --labgrid: host:port (default: $LG_COORDINATOR, "
            "else 127.0.0.1:20408)"),
        timeout: float = typer.Option(10.0, "--timeout", help="with --labgrid: coordinator "
                                      "reply timeout, s"),
    ) -> None:
        """List the serial ports of this host (device, description, hardware id), or with
        --labgrid the places and resources of a labgrid lab (exit 3 if unreachable)."""
        if labgrid:
            info = labgrid_listing(coordinator, timeout)
            if as_json:
                typer.echo(json.dumps(info, indent=2))
            else:
                for line in _labgrid_lines(info):
                    typer.echo(line)
            return
        rows = list_serial_ports()
        note = URL_NOTE.format(handlers=", ".join(_registered_schemes()) or "none")
        if as_json:
            typer.echo(json.dumps({"ports": rows, "note": note}, indent=2))
            return
        if not rows:
            typer.echo("no serial ports found")
        for row in rows:
            typer.echo(f"{row['device']}\t{row['description']}\t{row['hwid']}")
        typer.echo(note)

    @app.command("probe")
    def probe_cmd(
        port: str | None = typer.Option(None, "--port", help="pyserial URL or device path"),
        bench_file: Path | None = typer.Option(
            None, "--bench", help="bench config: probe its port (URL, labgrid place, baud)"),
        baud: int | None = typer.Option(
            None, "--baud", help="host baud, bit/s (default: the bench's, else "
            f"{DEFAULT_BENCH.profile.mcu.default_baud})"
        ),
        timeout: float = typer.Option(1.0, "--timeout", help="reply timeout, s"),
        as_json: bool = typer.Option(False, "--json", help="machine-readable output"),
    ) -> None:
        """Identify the device on a port or a bench config's port: *IDN?, STAT?, CONF? (exit 3
        if nothing answers); a labgrid:// place is locked and acquired for it, then released."""
        bench: BenchConfig | None = None
        if (port is None) == (bench_file is None):
            raise ConfigError("probe: give exactly one of --port URL or --bench CONFIG")
        if bench_file is not None:
            from benchctl.campaign.validation import load_bench

            bench = load_bench(bench_file)
            port = bench.resolved_url()
        assert port is not None
        if baud is None:
            baud = bench.host_baud() if bench is not None else (
                DEFAULT_BENCH.profile.mcu.default_baud)
        stop = threading.Event()
        with Signals(stop, raise_in_main=True):
            if port.lower().startswith("labgrid:"):
                from benchctl.bench.labgrid.hold import hold_bench
                from benchctl.bench.labgrid.places import parse_url

                if bench is None or bench.port.labgrid is None:
                    spec = parse_url(port)  # a one-line error for a malformed place URL
                    bench = BenchConfig.model_validate(
                        {"name": "probe", "port": {"labgrid": spec.model_dump(
                            exclude_none=True)}})
                with hold_bench(bench, lock=True, stop=stop,
                                on_note=lambda m: print(f"note: {m}", file=sys.stderr)):
                    info = probe(port, baud, timeout)
            else:
                info = probe(port, baud, timeout)
        if as_json:
            typer.echo(json.dumps(info, indent=2))
            return
        ident = info["identity"]
        assert isinstance(ident, dict)
        typer.echo(f"port      {port} @ {baud} baud")
        typer.echo(
            f"firmware  {ident['firmware']} {ident['version']} (build {ident['build']}) "
            f"on {ident['board']}"
        )
        sensor = "OK" if ident["sensor_ok"] else "MISSING"
        typer.echo(f"sensor    DEVID={ident['devid']} {sensor}")
        for key in ("stat", "conf"):
            fields = info[key]
            assert isinstance(fields, dict)
            typer.echo(f"{key:<9} " + " ".join(f"{k}={v}" for k, v in fields.items()))
