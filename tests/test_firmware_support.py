"""Helpers for the firmware tests (no tests here): build targets, run the SIL and QEMU.

The firmware lives in firmware/ (C). Tests skip with a reason when a tool is missing:
``make``/``gcc`` for host builds, ``arm-none-eabi-gcc`` for the images, ``qemu-system-arm``
for the emulator sessions.
"""

from __future__ import annotations

import contextlib
import functools
import os
import shutil
import socket
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import serial

REPO = Path(__file__).resolve().parents[1]
FIRMWARE = REPO / "firmware"
BUILD = FIRMWARE / "build"
SIL_BIN = BUILD / "host" / "benchctl-sil"
FW_ELF = BUILD / "stm32f103" / "benchctl-fw.elf"
QEMU_ELF = BUILD / "qemu" / "benchctl-fw-qemu.elf"
VECTORS = sorted((REPO / "tests" / "vectors").glob("*.txt"))

#: Hard wall-clock limit (s) of one QEMU session.
QEMU_TIMEOUT_S = 60.0


def require(*tools: str) -> None:
    """Skip the calling test when one of the executables is not on PATH.

    With ``BENCHCTL_REQUIRE_TOOLS=1`` (set by .ci/run) a missing tool fails the test instead,
    so CI can never pass by skipping the firmware."""
    missing = [t for t in tools if shutil.which(t) is None]
    if missing:
        if os.environ.get("BENCHCTL_REQUIRE_TOOLS") == "1":
            pytest.fail(f"needs {', '.join(missing)} (BENCHCTL_REQUIRE_TOOLS=1)")
        pytest.skip(f"needs {', '.join(missing)} (not installed)")


@functools.cache
def make(target: str) -> str:
    """Run ``make -C firmware <target>`` once per session; returns its stdout."""
    proc = subprocess.run(
        ["make", "-C", str(FIRMWARE), target], capture_output=True, text=True, timeout=300
    )
    if proc.returncode != 0:
        raise AssertionError(f"make {target} failed:\n{proc.stdout}\n{proc.stderr}")
    return proc.stdout


@contextlib.contextmanager
def sil_process(tmp_path: Path, *args: str) -> Iterator[Path]:
    """Start benchctl-sil with ``--link tmp_path/sil.tty``; yields the link path."""
    link = tmp_path / "sil.tty"
    proc = subprocess.Popen(
        [str(SIL_BIN), "--link", str(link), *args], stdout=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout is not None
        banner = proc.stdout.readline()
        assert banner.startswith("benchctl-sil: /dev/"), banner
        assert link.is_symlink()
        yield link
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:  # pragma: no cover - only if the SIL hangs
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, f"benchctl-sil exited with {proc.returncode}"
    assert not link.exists(), "benchctl-sil did not remove its link"


@contextlib.contextmanager
def sil_serial(tmp_path: Path, *args: str) -> Iterator[serial.Serial]:
    """A fresh SIL device and an open pyserial port on it."""
    with sil_process(tmp_path, *args) as link:
        ser = serial.Serial(str(link), 115200, timeout=2.0)
        try:
            yield ser
        finally:
            ser.close()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _handshake(ser: serial.SerialBase, deadline: float) -> bool:
    """PING until ``OK PONG``; False when another reply shows a byte was lost at boot."""
    while time.monotonic() < deadline:
        ser.write(b"PING\n")
        line = ser.readline()
        if line == b"OK PONG\r\n":
            return True
        if line:
            return False
    raise AssertionError("QEMU image did not answer PING")


@contextlib.contextmanager
def qemu_serial(elf: Path, attempts: int = 3) -> Iterator[serial.SerialBase]:
    """Boot ``elf`` in qemu-system-arm -M stm32vldiscovery with USART1 on a TCP server
    (deterministic -icount shift=3) and yield a pyserial ``socket://`` port on it.

    The guest starts when the client connects; the first PING handshake proves it is
    listening. If a boot-time byte was lost (the reply is not OK PONG), QEMU is restarted so
    the device's counters are those of a fresh power-up."""
    for _ in range(attempts):
        port = _free_port()
        cmd = [
            "qemu-system-arm",
            "-M",
            "stm32vldiscovery",
            "-nographic",
            "-monitor",
            "none",
            "-serial",
            f"tcp:127.0.0.1:{port},server=on,wait=on",
            "-semihosting-config",
            "enable=on,target=native",
            "-icount",
            "shift=3",
            "-kernel",
            str(elf),
        ]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        watchdog = threading.Timer(QEMU_TIMEOUT_S, proc.kill)  # hard limit of the session
        watchdog.start()
        start = time.monotonic()
        ser = None
        try:
            while ser is None:
                try:
                    ser = serial.serial_for_url(f"socket://127.0.0.1:{port}", timeout=1.0)
                except serial.SerialException:
                    if proc.poll() is not None or time.monotonic() - start > 10:
                        raise AssertionError(
                            f"QEMU did not start: {proc.stderr.read().decode()}"
                        ) from None
                    time.sleep(0.05)
            time.sleep(0.2)
            if not _handshake(ser, start + 15):
                continue
            time.sleep(0.05)
            ser.reset_input_buffer()
            ser.timeout = 2.0
            yield ser
            assert time.monotonic() - start < QEMU_TIMEOUT_S, "QEMU session over its time limit"
            return
        finally:
            watchdog.cancel()
            if ser is not None:
                ser.close()
            proc.kill()
            proc.wait(timeout=10)
    raise AssertionError(f"QEMU image lost boot-time bytes {attempts} times")


def cmd(ser: serial.SerialBase, line: str) -> str:
    """Send one command line, return its reply line without CR LF."""
    ser.write(line.encode() + b"\n")
    reply = ser.readline()
    assert reply.endswith(b"\r\n"), f"{line!r}: no reply line, got {reply!r}"
    return reply.decode("latin-1").rstrip("\r\n")
