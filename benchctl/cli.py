"""The ``benchctl`` command line (thin: parse, call, print).

Each sub-command lives in :mod:`benchctl.commands` and registers itself on the typer app.
A command's module is imported only when that command runs (or its own ``--help`` is
asked for): :class:`LazyGroup` knows every command's name, module and one-line summary from
:data:`COMMANDS`, so ``benchctl --help``, ``validate``, ``plan`` and ``ls`` load neither the
other commands nor what they import (scipy, matplotlib, numba: tests/test_startup.py). This
module also maps user errors to one-line messages and exit codes (see :mod:`benchctl.errors`).
"""

from __future__ import annotations

import contextlib
import importlib
import sys
from collections.abc import Iterator, MutableMapping
from pathlib import Path
from typing import Annotated, Any

import typer
import typer.core

from benchctl.errors import EXIT_INTERRUPTED, UserError

#: command → (module in :mod:`benchctl.commands` that registers it, the first sentence of its
#: help: what ``benchctl --help`` shows without importing the module). The order is the help's.
#: tests/test_startup.py checks both against the modules themselves.
COMMANDS: dict[str, tuple[str, str]] = {
    "validate": ("validate", "Validate campaign files and their bench configs; exit 0 if all "
                 "are valid, else 2."),
    "schema": ("validate", "Print the JSON Schema of campaign files (for editor completion)."),
    "plan": ("plan", "Expand a campaign and show what the bench profile predicts for every "
             "run."),
    "run": ("run", "Run a campaign on its bench(es); exit 0 only if every run completed."),
    "report": ("report", "Analyse a campaign's runs from their raw data and write the report."),
    "analyze": ("analyze", "Analyse one run file or CSV recording and print its metrics."),
    "compare": ("compare", "Compare the metrics of two results directories or run files."),
    "ls": ("ls", "List campaigns, their run directories, run counts and reports."),
    "export": ("export", "Write a run's (or a campaign's) curves, samples and metrics for "
               "other tools."),
    "ports": ("ports", "List the serial ports of this host (device, description, hardware "
              "id), or with --labgrid the places and resources of a labgrid lab (exit 3 if "
              "unreachable)."),
    "probe": ("ports", "Identify the device on a port or a bench config's port: *IDN?, STAT?, "
              "CONF? (exit 3 if nothing answers); a labgrid:// place is locked and acquired "
              "for it, then released."),
    "calibrate": ("calibrate", "Measure bit times per frame, SPI cost and sensor clock factor "
                  "through the protocol."),
}


_REGISTERED: dict[str, Any] = {}  # command name → typer CommandInfo, once per process


def _command_info(name: str) -> Any:
    """The typer ``CommandInfo`` of ``name``, registering its module on :data:`app` the first
    time (a module registers all its commands: validate + schema, ports + probe)."""
    if name not in _REGISTERED:
        module = importlib.import_module(f"benchctl.commands.{COMMANDS[name][0]}")
        before = len(app.registered_commands)
        module.register(app)
        for info in app.registered_commands[before:]:
            assert info.callback is not None
            _REGISTERED[info.name or typer.main.get_command_name(info.callback.__name__)] = info
    return _REGISTERED[name]


class _LazyCommands(MutableMapping[str, Any]):
    """The group's ``commands``: every name of :data:`COMMANDS` is a key; its click command is
    built on first access (:func:`_command_info`, :func:`_fix_metavars`)."""

    def __init__(self, loaded: dict[str, Any]) -> None:
        self._loaded = dict(loaded)

    def __getitem__(self, name: str) -> Any:
        if name not in self._loaded and name in COMMANDS:
            cmd = typer.main.get_command_from_info(
                _command_info(name), pretty_exceptions_short=app.pretty_exceptions_short,
                rich_markup_mode=app.rich_markup_mode)
            self._loaded[name] = _fix_metavars(cmd)
        return self._loaded[name]

    def __setitem__(self, name: str, cmd: Any) -> None:
        self._loaded[name] = cmd

    def __delitem__(self, name: str) -> None:
        del self._loaded[name]

    def __iter__(self) -> Iterator[str]:
        yield from COMMANDS
        yield from (n for n in self._loaded if n not in COMMANDS)

    def __len__(self) -> int:
        return len(set(COMMANDS) | set(self._loaded))

    def is_loaded(self, name: str) -> bool:
        return name in self._loaded


class LazyGroup(typer.core.TyperGroup):
    """The root group: commands imported on use; ``--help`` lists them from :data:`COMMANDS`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.commands = _LazyCommands({n: _fix_metavars(c) for n, c in self.commands.items()})

    def list_commands(self, ctx: Any) -> list[str]:
        return list(self.commands)

    def format_commands(self, ctx: Any, formatter: Any) -> None:
        """As typer's, with the summaries of :data:`COMMANDS` for modules not imported."""
        commands = self.commands
        assert isinstance(commands, _LazyCommands)
        names = self.list_commands(ctx)
        if not names:
            return
        limit = formatter.width - 6 - max(len(n) for n in names)
        rows = []
        for name in names:
            if commands.is_loaded(name) or name not in COMMANDS:
                cmd = commands[name]
                if cmd.hidden:
                    continue
                rows.append((name, cmd.get_short_help_str(limit)))
            else:
                rows.append((name, typer.core.TyperCommand(
                    name=name, help=COMMANDS[name][1]).get_short_help_str(limit)))
        with formatter.section("Commands"):
            formatter.write_dl(rows)


app = typer.Typer(
    name="benchctl",
    help="Declarative test-bench orchestration for MEMS accelerometer noise studies.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
    rich_markup_mode=None,
    cls=LazyGroup,
)


def pyserial_origin(module_file: str | None) -> str | None:
    """Which installed distribution's ``serial/__init__.py`` is *module_file*: ``pyserial``
    or labgrid's fork ``pyserial-labgrid`` (both install the package ``serial``; the one
    installed last owns the files). Decided by the sha256 each one's RECORD lists for that
    file; None if neither matches (e.g. a source checkout)."""
    import base64
    import hashlib
    import importlib.metadata

    if not module_file or not Path(module_file).is_file():
        return None
    digest = base64.urlsafe_b64encode(
        hashlib.sha256(Path(module_file).read_bytes()).digest()).rstrip(b"=").decode()
    for dist in ("pyserial-labgrid", "pyserial"):
        try:
            files = importlib.metadata.files(dist) or []
        except importlib.metadata.PackageNotFoundError:
            continue
        for f in files:
            if str(f).replace("\\", "/") == "serial/__init__.py" and f.hash is not None \
                    and f.hash.mode == "sha256" and f.hash.value == digest:
                return dist
    return None


def version_text() -> str:
    """``benchctl X.Y.Z`` plus the Python and the pyserial actually imported (module path and
    distribution), since a labgrid install brings its own pyserial fork."""
    import platform

    import serial

    import benchctl

    where = getattr(serial, "__file__", None)
    origin = pyserial_origin(where)
    which = {"pyserial-labgrid": "pyserial-labgrid, labgrid's fork", None: "origin unknown"}
    return (f"benchctl {benchctl.__version__}\n"
            f"python {platform.python_version()}\n"
            f"pyserial {getattr(serial, '__version__', '?')} "
            f"({which.get(origin, origin)}; {Path(where or '?').parent})")


def _version(value: bool) -> None:
    if value:
        print(version_text())
        raise typer.Exit(0)


@app.callback()
def _root(
    version: Annotated[bool, typer.Option(
        "--version", callback=_version, is_eager=True,
        help="Print the versions of benchctl, Python and pyserial and exit.")] = False,
) -> None:
    """Declarative test-bench orchestration for MEMS accelerometer noise studies."""

#: Help metavars by annotation (typer's defaults read ``<list[Path]>``, ``<bool>``, ``{file}``).
_METAVARS: dict[Any, str] = {Path: "PATH", list[Path]: "PATH", int: "N", float: "X",
                             list[str]: "TEXT",
                             str: "TEXT"}


def _fix_metavars(cmd: Any) -> Any:
    """``cmd`` with consistent help metavars: an argument is shown by its name
    (``CAMPAIGN``), an option value as ``PATH``/``N``/``X``/``TEXT``, a flag with none."""
    for p in cmd.params:
        if getattr(p, "is_flag", False) or p.metavar is not None:
            continue
        desc = getattr(p, "type_descriptor", None)
        if p.param_type_name == "argument":
            p.metavar = (p.name or "arg").upper()
            p.display_type = lambda ctx: ""  # the name says it; typer adds <path>
        elif desc is not None and desc.annotation in _METAVARS:
            p.metavar = _METAVARS[desc.annotation]
    return cmd


def command() -> Any:
    """The click command of :data:`app` (a :class:`LazyGroup`: each sub-command is built, with
    :func:`_fix_metavars`, when first used)."""
    return _fix_metavars(typer.main.get_command(app))


def _argv(args: list[str]) -> list[str]:
    """``--resume=DIR`` as ``--resume DIR`` (the flag takes the run directory as the optional
    positional argument after the campaign, so both spellings of the help's ``--resume [DIR]``
    work)."""
    out: list[str] = []
    for a in args:
        if a.startswith("--resume=") and a != "--resume=":
            out += ["--resume", a.split("=", 1)[1]]
        else:
            out.append(a)
    return out


def main() -> None:
    """Console-script entry point: user errors become one line on stderr and an exit code."""
    try:
        code = command()(args=_argv(sys.argv[1:]), standalone_mode=False, prog_name="benchctl")
        if isinstance(code, int) and code:
            sys.exit(code)
    except UserError as exc:
        print(f"benchctl: {exc}", file=sys.stderr)
        sys.exit(exc.exit_code)
    except KeyboardInterrupt:
        print("benchctl: interrupted", file=sys.stderr)
        sys.exit(EXIT_INTERRUPTED)
    except Exception as exc:  # click usage errors and friends
        # typer >= 0.16 vendors click as typer._click: its exceptions are not click's.
        click_errors: list[type[BaseException]] = []
        for mod in ("typer._click.exceptions", "click.exceptions"):
            with contextlib.suppress(ImportError):
                click_errors.append(importlib.import_module(mod).ClickException)
        if isinstance(exc, typer.Exit) or type(exc).__name__ == "Exit":
            sys.exit(getattr(exc, "exit_code", 0))
        if isinstance(exc, tuple(click_errors)):
            exc.show()  # type: ignore[attr-defined]
            sys.exit(2)
        if isinstance(exc, typer.Abort) or type(exc).__name__ == "Abort":
            print("benchctl: aborted", file=sys.stderr)
            sys.exit(EXIT_INTERRUPTED)
        raise
