"""Shared test helper: run benchctl's real console entry point in-process."""

from __future__ import annotations

import sys

import pytest

from benchctl.cli import main


def run_cli(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """Run ``benchctl ARGS`` via :func:`benchctl.cli.main`; return (exit code, stdout, stderr)."""
    old = sys.argv
    sys.argv = ["benchctl", *args]
    code = 0
    try:
        main()
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    finally:
        sys.argv = old
    out, err = capsys.readouterr()
    return code, out, err
