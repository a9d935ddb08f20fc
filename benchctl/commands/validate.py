"""``benchctl validate FILE...`` and ``benchctl schema``.

``validate`` checks campaign files and the bench configs they reference (a file with
``port``/``profile`` but no ``sweep`` is checked as a bench config). One line per file:
``ok: FILE (N runs)`` on stdout, or the error ``file:line:col: field: problem`` on stderr.
Exit 0 when all files are valid, else 2. ``schema`` prints the JSON Schema of campaign files
(for editor completion).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer

from benchctl.campaign.load import prepare
from benchctl.campaign.models import Campaign
from benchctl.campaign.validation import bench_from_loaded
from benchctl.campaign.yaml_io import load_yaml
from benchctl.errors import EXIT_INVALID_INPUT, ConfigError, UserError


def validate_files(files: list[Path], bench: Path | None = None) -> int:
    """Validate each file, print one line per file, return the exit code (0 or 2)."""
    failed = False
    for path in files:
        try:
            line = validate_one(path, bench)
        except UserError as exc:
            failed = True
            print(str(exc), file=sys.stderr)
        except RecursionError:
            failed = True
            print(f"{path}:1:1: input nested too deeply", file=sys.stderr)
        else:
            print(line)
    return EXIT_INVALID_INPUT if failed else 0


def is_bench_config(data: object) -> bool:
    """A mapping without ``sweep`` but with bench keys is a bench config (configs/*.yaml)."""
    return (
        isinstance(data, dict)
        and "sweep" not in data
        and any(k in data for k in ("port", "profile", "simulator"))
    )


def validate_one(path: Path, bench: Path | None = None) -> str:
    """Validate one campaign (or bench config) file; the ``ok: …`` line, or UserError."""
    loaded = load_yaml(path, what="a campaign mapping")
    if is_bench_config(loaded.data):
        config = bench_from_loaded(loaded)
        return f"ok: {path} (bench config {config.name!r})"
    try:
        n = len(prepare(path, bench).runs)
    except ConfigError as exc:  # also list analysis:/limits:/expect: problems of the file
        try:
            check_report_sections(path)
        except ConfigError as more:
            lines = str(exc).splitlines()
            extra = [ln for ln in str(more).splitlines() if ln not in lines]
            raise ConfigError("\n".join(lines + extra)) from None
        raise
    check_report_sections(path)
    return f"ok: {path} ({n} run{'s' * (n != 1)})"


def check_report_sections(path: Path) -> None:
    """Validate the campaign's ``analysis:`` settings and ``limits:`` metric names as the
    report will (ConfigError ``file:line:col: …``), so a typo fails before an overnight run."""
    from benchctl.report.compute.campaign_info import load_campaign_info

    load_campaign_info(Path(path), None, str(path))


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
