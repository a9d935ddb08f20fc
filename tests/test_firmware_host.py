"""The firmware's host-compiled C tests and the bounded parser fuzz run (make targets)."""

from __future__ import annotations

import re
import subprocess

import pytest
from test_firmware_support import FIRMWARE, require

pytestmark = pytest.mark.firmware


def test_host_unit_tests_pass() -> None:
    require("make", "gcc")
    proc = subprocess.run(
        ["make", "-C", str(FIRMWARE), "host-test"], capture_output=True, text=True, timeout=300
    )
    m = re.search(r"(\d+) passed, (\d+) failed", proc.stdout)
    assert m is not None, proc.stdout + proc.stderr
    passed, failed = int(m.group(1)), int(m.group(2))
    assert failed == 0, proc.stdout
    assert passed >= 500
    assert proc.returncode == 0


@pytest.mark.slow
def test_parser_fuzz_bounded() -> None:
    require("make", "clang")
    proc = subprocess.run(
        ["make", "-C", str(FIRMWARE), "fuzz", "FUZZ_SECONDS=8"],
        capture_output=True,
        text=True,
        timeout=240,
    )
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-3000:]
    m = re.search(r"stat::number_of_executed_units:\s+(\d+)", out)
    assert m is not None, out[-3000:]
    assert int(m.group(1)) > 1000
    assert "ERROR: AddressSanitizer" not in out and "runtime error" not in out
