"""Open a bench's serial port from its pyserial URL (no knowledge of what is behind it).

Any URL pyserial understands works: a device path (``/dev/ttyUSB0``, ``COM3``),
``rfc2217://host:port``, ``socket://host:port``, ``hwgrep://regex``, ``loop://``, and every
scheme provided by a package registered in the entry-point group ``benchctl.serial_handlers``
(a package ``pkg`` provides scheme ``x`` with a module ``pkg.protocol_x``).

A labgrid bench (``port.labgrid``, pseudo-URL ``labgrid://host:port/place``) is opened through
the serial port its place publishes: :func:`benchctl.bench.labgrid.places.serial_url` asks the
coordinator at every open (``rfc2217://host:port`` of the exporter's ser2net), so the place
must be usable by this ``host/user``: acquired by it (``benchctl run``, ``probe`` and
``calibrate`` do that; by hand: ``labgrid-client -p PLACE acquire``) or allowed by its holder
(``labgrid-client -p PLACE allow host/user``).

pyserial swallows an ImportError raised inside a handler module and reports
"protocol 'x' not known" instead; :func:`open_port` imports the handler itself first so that
a broken handler is reported with its module name and the real error.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util

import serial

from benchctl.bench.config import BenchConfig
from benchctl.errors import BenchUnavailable, UserError

ENTRY_POINT_GROUP = "benchctl.serial_handlers"
BUILTIN_PACKAGES = ("serial.urlhandler",)


def handler_packages() -> list[str]:
    """Package names registered in ``benchctl.serial_handlers`` (entry-point values)."""
    eps = importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)
    return sorted({ep.value.split(":", 1)[0].strip() for ep in eps})


def register_handlers() -> list[str]:
    """Append the registered handler packages to ``serial.protocol_handler_packages``."""
    pkgs = handler_packages()
    for pkg in pkgs:
        if pkg not in serial.protocol_handler_packages:
            serial.protocol_handler_packages.append(pkg)
    return pkgs


def url_scheme(url: str) -> str | None:
    """Lower-cased scheme of a URL (``sim``, ``rfc2217``…), None for a plain device path."""
    if "://" not in url:
        return None
    return url.split("://", 1)[0].lower()


def check_handler_import(scheme: str, packages: list[str]) -> None:
    """Import ``<pkg>.protocol_<scheme>`` for each package; surface real import failures.

    A missing module is fine (another package may provide the scheme); any other error raised
    while importing an existing handler module becomes a BenchUnavailable naming the module.
    """
    for pkg in [*BUILTIN_PACKAGES, *packages]:
        name = f"{pkg}.protocol_{scheme}"
        try:
            if importlib.util.find_spec(pkg) is None:
                continue
            if importlib.util.find_spec(name) is None:
                continue
        except (ImportError, ValueError) as exc:
            raise BenchUnavailable(
                f"serial handler package {pkg!r} cannot be imported: {type(exc).__name__}: {exc}"
            ) from exc
        try:
            importlib.import_module(name)
        except Exception as exc:
            raise BenchUnavailable(
                f"serial handler {name} for '{scheme}://' failed to import: "
                f"{type(exc).__name__}: {exc}"
            ) from exc
        return


def url_problem(url: str) -> str | None:
    """What the URL's serial handler finds wrong with *url* without opening it, through the
    handler module's optional ``check_url(url)`` (raises ValueError); None: nothing found, or
    the handler has no such check (device paths, labgrid places, pyserial's own schemes)."""
    scheme = url_scheme(url)
    if scheme is None or scheme == "labgrid":
        return None
    for pkg in [*BUILTIN_PACKAGES, *handler_packages()]:
        name = f"{pkg}.protocol_{scheme}"
        try:
            if importlib.util.find_spec(pkg) is None or importlib.util.find_spec(name) is None:
                continue
            check = getattr(importlib.import_module(name), "check_url", None)
        except Exception:  # a broken handler is reported when the port is opened
            return None
        if check is None:
            return None
        try:
            check(url)
        except ValueError as exc:
            return " ".join(str(exc).split())
        return None
    return None


def open_url(
    url: str, *, baudrate: int, timeout_s: float, write_timeout_s: float
) -> serial.SerialBase:
    """Open a pyserial URL (or a ``labgrid://`` place, see :func:`labgrid_url`). Raises
    BenchUnavailable (one line: URL + OS error) on failure."""
    scheme = url_scheme(url)
    if scheme == "labgrid":
        url = labgrid_url(url)
        scheme = url_scheme(url)
    packages = register_handlers()
    if scheme is not None:
        check_handler_import(scheme, packages)
    # pyserial's rfc2217 client raises NotImplementedError for any write timeout
    write_timeout = None if scheme == "rfc2217" else write_timeout_s
    try:
        return serial.serial_for_url(
            url, baudrate=baudrate, timeout=timeout_s, write_timeout=write_timeout
        )
    except UserError:
        raise  # e.g. a handler rejecting its URL's config file: the handler's own message
    except Exception as exc:  # any other open failure: SerialException, OSError, ValueError…
        detail = " ".join(str(exc).split()) or type(exc).__name__
        raise BenchUnavailable(f"cannot open port {url}: {detail}") from exc


def labgrid_url(url: str) -> str:
    """The serial URL (``rfc2217://host:port``) behind a ``labgrid://[host:port]/place`` URL
    now; the place must be acquired by this host/user. BenchUnavailable otherwise."""
    from benchctl.bench.labgrid.places import parse_url, serial_url

    return serial_url(parse_url(url))


def open_port(bench: BenchConfig) -> serial.SerialBase:
    """Open the bench's port at its host baud with its read/write timeouts (s); a labgrid
    bench's port is looked up on its coordinator first (at every call)."""
    url = bench.resolved_url()
    if bench.port.labgrid is not None:
        from benchctl.bench.labgrid.places import serial_url

        url = serial_url(bench.port.labgrid)
    return open_url(
        url,
        baudrate=bench.host_baud(),
        timeout_s=bench.port.timeout_s,
        write_timeout_s=bench.port.write_timeout_s,
    )
