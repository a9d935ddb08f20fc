"""The ``benchctl`` command line (thin: parse, call, print).

Each sub-command lives in :mod:`benchctl.commands` and registers itself on the typer app;
this module only assembles them and maps user errors to one-line messages and exit codes
(see :mod:`benchctl.errors`).
"""

from __future__ import annotations

import contextlib
import importlib
import sys

import typer

from benchctl.commands import analyze, plan, ports, report, run, validate
from benchctl.errors import EXIT_INTERRUPTED, UserError

app = typer.Typer(
    name="benchctl",
    help="Declarative test-bench orchestration for MEMS accelerometer noise studies.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

for module in (validate, plan, run, report, analyze, ports):
    module.register(app)


def main() -> None:
    """Console-script entry point: user errors become one line on stderr and an exit code."""
    try:
        code = app(standalone_mode=False)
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
