"""``benchctl validate FILE...`` and ``benchctl schema``.

``validate`` checks campaign files (and the bench configs they reference) and prints one
line per file: ``ok: FILE (N runs)`` on stdout, or the error ``file:line:col: field: problem``
on stderr. Exit 0 when all files are valid, else 2. ``schema`` prints the JSON Schema of
campaign files (for editor completion).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer

from benchctl.campaign import Campaign, prepare
from benchctl.errors import EXIT_INVALID_INPUT, UserError


def validate_files(files: list[Path], bench: Path | None = None) -> int:
    """Validate each file, print one line per file, return the exit code (0 or 2)."""
    failed = False
    for path in files:
        try:
            prepared = prepare(path, bench)
        except UserError as exc:
            failed = True
            print(str(exc), file=sys.stderr)
        except RecursionError:
            failed = True
            print(f"{path}:1:1: input nested too deeply", file=sys.stderr)
        else:
            n = len(prepared.runs)
            print(f"ok: {path} ({n} run{'s' * (n != 1)})")
    return EXIT_INVALID_INPUT if failed else 0


def campaign_schema() -> dict[str, object]:
    """JSON Schema (draft 2020-12) of campaign files, input form."""
    schema = Campaign.model_json_schema(mode="validation")
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "benchctl campaign file"
    return schema


def register(app: typer.Typer) -> None:
    """Register ``validate`` and ``schema``."""

    @app.command("validate")
    def validate_cmd(
        files: Annotated[list[Path], typer.Argument(help="campaign files (campaigns/*.yaml)")],
        bench: Annotated[
            Path | None, typer.Option("--bench", help="check against this bench config instead")
        ] = None,
    ) -> None:
        """Validate campaign files and their bench configs; exit 0 if all are valid, else 2."""
        code = validate_files(files, bench)
        if code:
            sys.exit(code)  # (typer.Exit codes are dropped by standalone_mode=False)

    @app.command("schema")
    def schema_cmd() -> None:
        """Print the JSON Schema of campaign files (for editor completion)."""
        print(json.dumps(campaign_schema(), indent=2))
