"""A bench whose MCU runs on its HSI (issue 23 item 8): the host no longer ignores
``STAT? CLK=HSI``. The SIL runs the real firmware with ``--hsi`` (8 MHz kernel clocks, CLK=HSI)
and ``--mcu-ppm`` (its clock that much fast against the host's), in real time: the MCU's own
counters cannot see the error, the host's clock can."""

from __future__ import annotations

from pathlib import Path

import pytest
import serial
import yaml
from test_firmware_support import REPO, make, require, sil_process

from benchctl.acquire.capture import capture_run
from benchctl.bench.config import BenchConfig
from benchctl.bench.device import HSI_NOTE, ConfigMismatch, Device
from benchctl.campaign.spec import CaptureSpec, RunSpec

pytestmark = pytest.mark.firmware


@pytest.fixture(autouse=True)
def _built() -> None:
    require("make", "gcc")
    make("sil")


def _bench(link: Path, hsi_profile: bool) -> BenchConfig:
    data = yaml.safe_load((REPO / "configs" / "sil.yaml").read_text())
    data["port"]["url"] = str(link)
    if hsi_profile:  # a profile that knows the MCU is on the HSI (8 MHz kernel clocks)
        data["profile"]["mcu"]["usart_clock_hz"] = 8e6
        data["profile"]["mcu"]["spi_clock_source_hz"] = 8e6
    return BenchConfig.model_validate(data)


def _spec(frames: int = 4000) -> RunSpec:
    return RunSpec(run_id="hsi", campaign="hsi", index=0, odr_hz=3200, spi_hz=2e6,
                   usart_baud=115200, axis="z", read_mode="burst",
                   capture=CaptureSpec(frames=frames))


def _capture(tmp_path: Path, frames: int, *sil_args: str):  # type: ignore[no-untyped-def]
    with sil_process(tmp_path, "--hsi", *sil_args) as link:
        bench = _bench(link, True)
        ser = serial.Serial(str(link), 115200, timeout=0.05)
        try:
            dev = Device(ser, timeout_s=1.0, profile=bench.profile)
            return capture_run(dev, _spec(frames), bench)
        finally:
            ser.close()


def test_hsi_with_the_hse_profile_says_why_the_readback_differs(tmp_path: Path) -> None:
    with sil_process(tmp_path, "--hsi") as link:
        bench = _bench(link, False)
        ser = serial.Serial(str(link), 115200, timeout=0.05)
        try:
            dev = Device(ser, timeout_s=1.0, profile=bench.profile)
            with pytest.raises(ConfigMismatch, match=r"CONF SPI='2000000'.*CLK=HSI") as info:
                dev.configure(_spec(), bench.profile)
        finally:
            ser.close()
    assert info.value.readback.on_hsi


@pytest.mark.slow
def test_hsi_run_fails_when_the_host_clock_disagrees(tmp_path: Path) -> None:
    # the HSI 2.5 % fast (its limit over temperature): every MCU rate 2.5 % high, its TICKS
    # too; the host sees it over 5.7 s (its bound grows with the SIL's own pacing hiccups on
    # a loaded machine: 1 % would take a 57 ms stall)
    rec = _capture(tmp_path, 20000, "--mcu-ppm", "25000")
    assert rec.status == "failed" and rec.error is not None, (rec.status, rec.readback)
    assert "clock check" in rec.error and "CLK=HSI" in rec.error and "+2." in rec.error
    assert rec.end is not None and rec.end.frames == 20000  # the data are kept
    assert rec.mcu_frame_rate_hz == pytest.approx(rec.prediction.frame_rate_hz, rel=1e-3)  # type: ignore[union-attr]
    # on its trimmed frequency the same run passes, with the warning in the run file's notes
    (tmp_path / "ok").mkdir()
    good = _capture(tmp_path / "ok", 4000)
    assert good.status == "complete", good.error
    assert good.readback is not None and HSI_NOTE in good.readback.notes
    assert any(n.startswith("CLK=HSI: host-timed frame rate") for n in good.readback.notes)
