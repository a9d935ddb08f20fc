"""The simulated bench: a pyserial ``sim://`` URL handler running the benchctl firmware
protocol over physically modelled MCU timing and an ADXL346 register/noise model.

Public API: :func:`quick_stream`, :func:`quick_truth`, :class:`StreamTruth`,
:func:`reset_devices`. The URL handler is :mod:`benchctl.sim.protocol_sim` (pyserial finds it
through ``serial.protocol_handler_packages`` = ``benchctl.sim``). See docs/simulator.md.
"""

from __future__ import annotations

from benchctl.sim.quick import StreamTruth, iter_quick_stream, quick_stream, quick_truth
from benchctl.sim.registry import reset_devices

__all__ = ["StreamTruth", "iter_quick_stream", "quick_stream", "quick_truth", "reset_devices"]
