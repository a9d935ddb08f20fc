"""Helpers for tests that use the simulator directly (not needed by benchctl itself)."""

from __future__ import annotations

import serial

from benchctl.sim.registry import reset_devices

HANDLER_PACKAGE = "benchctl.sim"


def register_handler() -> None:
    """Make ``sim://`` known to ``serial.serial_for_url`` (idempotent)."""
    if HANDLER_PACKAGE not in serial.protocol_handler_packages:
        serial.protocol_handler_packages.append(HANDLER_PACKAGE)


def open_sim(url: str = "sim://", *, baudrate: int = 115200, timeout: float = 1.0,
             fresh: bool = False) -> serial.SerialBase:
    """Open a ``sim://`` URL (``fresh=True`` forgets all boards first)."""
    register_handler()
    if fresh:
        reset_devices()
    return serial.serial_for_url(url, baudrate=baudrate, timeout=timeout)


__all__ = ["open_sim", "register_handler", "reset_devices"]
