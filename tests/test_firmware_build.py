"""The firmware build itself: the version/build defines are a dependency of the images (a
changed VERSION rebuilds, an unchanged one does not), and the ELF is reproducible: two builds
of the same tree in different directories give byte-identical .elf and .bin files."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from test_firmware_support import FIRMWARE, require

pytestmark = pytest.mark.firmware

IMAGE = Path("build/stm32f103/benchctl-fw")


def _copy_tree(dst: Path) -> Path:
    shutil.copytree(FIRMWARE, dst, ignore=shutil.ignore_patterns("build"))
    return dst


def _start_fw(tree: Path, version: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        ["make", "-C", str(tree), "fw", f"VERSION={version}", "FW_BUILD=repro"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def _wait(proc: subprocess.Popen[str]) -> str:
    out, _ = proc.communicate(timeout=300)
    assert proc.returncode == 0, out
    return out


def _make_fw(tree: Path, version: str) -> str:
    return _wait(_start_fw(tree, version))


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_version_is_a_dependency_and_the_elf_is_reproducible(tmp_path: Path) -> None:
    require("make", "arm-none-eabi-gcc")
    a = _copy_tree(tmp_path / "a" / "firmware")
    b = _copy_tree(tmp_path / "somewhere" / "much" / "deeper" / "firmware")
    other = _start_fw(b, "1.0.1")  # meanwhile: another directory, built once
    assert "arm-none-eabi-gcc" in _make_fw(a, "1.0.0")
    assert b"benchctl-fw,1.0.0,repro," in (a / IMAGE).with_suffix(".bin").read_bytes()
    # a new version after a build: rebuilt, and the image says so
    assert "arm-none-eabi-gcc" in _make_fw(a, "1.0.1")
    assert b"benchctl-fw,1.0.1,repro," in (a / IMAGE).with_suffix(".bin").read_bytes()
    assert b"1.0.0" not in (a / IMAGE).with_suffix(".bin").read_bytes()
    # the same again: nothing to do
    assert "arm-none-eabi-gcc" not in _make_fw(a, "1.0.1")
    # the other directory: identical bytes (-ffile-prefix-map)
    _wait(other)
    for suffix in (".elf", ".bin"):
        assert _digest((a / IMAGE).with_suffix(suffix)) == _digest((b / IMAGE).with_suffix(suffix))
    assert str(tmp_path).encode() not in (a / IMAGE).with_suffix(".elf").read_bytes()


def _stub_python3(tmp_path: Path) -> dict[str, str]:
    """An environment whose ``python3`` on PATH is a stub that fails (a system interpreter
    without the project's packages)."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    stub = bin_dir / "python3"
    stub.write_text("#!/bin/sh\necho 'system python3 called' >&2\nexit 97\n")
    stub.chmod(0o755)
    return {**os.environ, "PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}"}


@pytest.mark.parametrize(("target", "tools"), [("sil-test", ("make", "cc")),
                                               ("qemu-test", ("make", "arm-none-eabi-gcc"))])
def test_session_targets_use_the_project_interpreter(
    tmp_path: Path, target: str, tools: tuple[str, ...]
) -> None:
    """``make -C firmware sil-test``/``qemu-test`` run pytest with the project's interpreter
    (PROJECT_PYTHON, default ../.venv/bin/python), never the system ``python3`` (issue 23)."""
    require(*tools)
    env = _stub_python3(tmp_path)
    proc = subprocess.run(
        ["make", "-C", str(FIRMWARE), target, f"PROJECT_PYTHON={sys.executable}",
         "PYTEST_ARGS=--collect-only -q -p no:cacheprovider"],
        capture_output=True, text=True, timeout=300, env=env,
    )
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-3000:]
    assert "system python3 called" not in out
    assert "tests collected" in out or "test_firmware_" in out, out[-2000:]


def test_session_target_without_the_venv_says_what_to_do(tmp_path: Path) -> None:
    require("make", "cc")
    proc = subprocess.run(
        ["make", "-C", str(FIRMWARE), "sil-test", f"PROJECT_PYTHON={tmp_path / 'no-venv'}"],
        capture_output=True, text=True, timeout=300, env=_stub_python3(tmp_path),
    )
    assert proc.returncode != 0
    assert "make venv" in proc.stderr and "PROJECT_PYTHON" in proc.stderr
    assert "system python3 called" not in proc.stdout + proc.stderr
