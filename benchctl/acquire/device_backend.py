"""The real executor backend: port URL -> :class:`benchctl.bench.device.Device` ->
:func:`benchctl.acquire.capture.capture_run` -> :func:`benchctl.acquire.store.write_run`.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from benchctl.acquire.backend import Progress
from benchctl.bench.config import BenchConfig
from benchctl.campaign.spec import RunSpec
from benchctl.errors import (
    ConfigError,
)

# ----------------------------------------------------------------------------- real backend


class DeviceBackend:
    """transport.open_port → device.Device → capture.capture_run → store.write_run."""

    def __init__(self, campaign_context: dict[str, Any]) -> None:
        self.campaign_context = campaign_context  # name, path, text, sha256

    def connect(self, bench: BenchConfig) -> Any:
        from benchctl.bench.device import Device
        from benchctl.bench.transport import open_port

        ser = open_port(bench)
        try:
            return Device(ser, timeout_s=bench.port.timeout_s, profile=bench.profile)
        except Exception:
            ser.close()
            raise

    def disconnect(self, handle: Any) -> None:
        with contextlib.suppress(Exception):
            handle.ser.close()

    def capture(
        self,
        handle: Any,
        spec: RunSpec,
        bench: BenchConfig,
        progress: Callable[[Progress], None],
        should_stop: Callable[[], bool],
    ) -> Any:
        from benchctl.acquire.capture import capture_run

        def relay(p: Any) -> None:
            progress(Progress(int(p.frames), int(p.frames_total), float(p.bytes_per_s),
                              int(p.sync_losses), str(p.phase)))

        return capture_run(handle, spec, bench, progress=relay, should_stop=should_stop)

    def failed_record(self, spec: RunSpec, bench: BenchConfig, reason: str) -> Any:
        from benchctl.acquire.capture import RunRecord

        return RunRecord(spec=spec, status="failed", error=reason,
                         error_type=reason.split(":", 1)[0] if ":" in reason else None)

    def write(self, path: Path, record: Any, context: dict[str, Any], bench: BenchConfig) -> Path:
        from benchctl.acquire.store import RunContext, write_run

        cc = self.campaign_context
        ctx = RunContext(
            campaign_name=cc["name"], campaign_path=cc["path"], campaign_text=cc["text"],
            campaign_sha256=cc["sha256"], bench=bench, extra=context,
            metadata=cc.get("metadata", {}),
        )
        return write_run(path, record, ctx)

    def verify_complete(self, path: Path, spec: RunSpec) -> str | None:
        from benchctl.acquire.runfile import read_run

        try:
            run = read_run(path)
        except ConfigError as exc:
            return str(exc).replace(f"{path}: ", "", 1)
        if run.status != "complete":
            return f"status {run.status}"
        got = (run.spec.campaign, run.spec.index, run.spec.run_id)
        if got != (spec.campaign, spec.index, spec.run_id):
            return (f"it holds run {run.spec.index} {run.spec.run_id} of campaign "
                    f"'{run.spec.campaign}', not run {spec.index} {spec.run_id}")
        return None
