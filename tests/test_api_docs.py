"""docs/api.md runs as written: its ``sh`` and ``python`` blocks, in order, in a scratch
directory holding a copy of campaigns/smoke.yaml (run on the simulated bench)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "api.md"
BLOCK = re.compile(r"^```(sh|python)\n(.*?)^```", re.S | re.M)


def blocks(text: str) -> list[tuple[str, str]]:
    """(language, code) of every fenced sh/python block, in document order."""
    return [(m.group(1), m.group(2)) for m in BLOCK.finditer(text)]


def test_the_block_parser_finds_both_kinds() -> None:
    found = blocks("x\n```sh\nbenchctl ls\n```\n```python\nprint(1)\n```\n```text\nno\n```\n")
    assert found == [("sh", "benchctl ls\n"), ("python", "print(1)\n")]


def test_every_example_of_the_api_page_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "campaigns").mkdir()
    shutil.copy(ROOT / "campaigns" / "smoke.yaml", tmp_path / "campaigns")
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    bindir = tmp_path / "bin"  # `benchctl` on PATH = this interpreter's package
    bindir.mkdir()
    (bindir / "benchctl").write_text(f'#!/bin/sh\nexec "{sys.executable}" -m benchctl "$@"\n')
    (bindir / "benchctl").chmod(0o755)
    env["PATH"] = f"{bindir}{os.pathsep}{env['PATH']}"
    found = blocks(DOC.read_text(encoding="utf-8"))
    assert [lang for lang, _ in found].count("python") >= 4 and found[0][0] == "sh"
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {"__name__": "api_doc"}
    for lang, code in found:
        if lang == "sh":
            for line in code.splitlines():
                if not line.strip() or line.startswith("#"):
                    continue
                proc = subprocess.run(line, shell=True, cwd=tmp_path, env=env,
                                      capture_output=True, text=True, timeout=300)
                assert proc.returncode == 0, f"{line}: {proc.stderr[-2000:]}"
        else:
            exec(compile(code, f"{DOC.name} block", "exec"), namespace)
    out = capsys.readouterr().out
    assert "g LSB s" in out and "µg/√Hz ['odr', 'usart_baud']" in out
