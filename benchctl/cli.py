"""The ``benchctl`` command line (thin: parse, call, print).

Each sub-command lives in :mod:`benchctl.commands` and registers itself on the typer app;
this module only assembles them and maps uncaught user errors to one-line messages.
"""

from __future__ import annotations

import typer

from benchctl.commands import analyze, plan, ports, report, run, validate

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
    """Console-script entry point."""
    app()
