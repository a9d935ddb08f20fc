"""tests/vectors/*.txt against the firmware: the host SIL binary and the QEMU image.

(The simulator runs the same transcripts in tests/test_vectors.py, with the same runner.)
"""

from __future__ import annotations

from pathlib import Path

import pytest
from test_firmware_support import QEMU_ELF, VECTORS, make, qemu_serial, require, sil_serial
from vector_runner import parse_vector, run_vector

pytestmark = pytest.mark.firmware


def test_vectors_exist() -> None:
    assert len(VECTORS) >= 6


@pytest.mark.parametrize("path", VECTORS, ids=[p.stem for p in VECTORS])
def test_vector_on_sil(path: Path, tmp_path: Path) -> None:
    require("make", "gcc")
    make("sil")
    with sil_serial(tmp_path) as ser:
        assert run_vector(ser, path, line_timeout_s=3.0) == len(parse_vector(path))


@pytest.mark.parametrize("path", VECTORS, ids=[p.stem for p in VECTORS])
def test_vector_on_qemu(path: Path) -> None:
    require("make", "arm-none-eabi-gcc", "qemu-system-arm")
    make("fw-qemu")
    with qemu_serial(QEMU_ELF) as ser:
        assert run_vector(ser, path, line_timeout_s=5.0) == len(parse_vector(path))
