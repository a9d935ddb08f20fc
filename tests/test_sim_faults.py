"""Fault injection of the simulated bench: each fault's behaviour, seeded."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import serial
import yaml

from benchctl.sim.faults import FaultConfig
from benchctl.sim.registry import get_device, reset_devices
from benchctl.sim.testing import open_sim

N = 3000  # frames per test stream (3200 Hz ODR, 115200 baud: ~0.87 s)


@pytest.fixture(autouse=True)
def _fresh() -> None:
    reset_devices()


def cmd(ser: serial.SerialBase, line: str) -> str:
    ser.write(line.encode() + b"\n")
    return ser.read_until(b"\n").decode("latin-1").rstrip("\r\n")


def capture(url: str, n: int = N) -> bytes:
    """Everything the host receives for ``STREAM n`` (until the line goes quiet for 1 s)."""
    reset_devices()
    ser = open_sim(url, timeout=1.0)
    assert cmd(ser, "ODR 3200") == "OK 3200"
    ser.write(f"STREAM {n}\n".encode())
    out = bytearray()
    while True:
        chunk = ser.read(65536)
        if not chunk:
            break
        out += chunk
    ser.close()
    return bytes(out)


def clean_len(n: int = N) -> int:
    return len(capture("sim://f?seed=1", n))


def test_fault_config_parsing() -> None:
    f = FaultConfig.model_validate({"garbage_len": "4-32", "drop": "1e-4", "unresponsive": "1"})
    assert f.garbage_len == (4, 32) and f.drop == 1e-4 and f.unresponsive
    assert FaultConfig.model_validate({"garbage_len": "8"}).garbage_len == (8, 8)
    assert FaultConfig(baud_skew_pct=5).clock_factor == pytest.approx(1.05)
    with pytest.raises(ValueError):
        FaultConfig.model_validate({"drop": -0.1})


def test_drops_lose_bytes_deterministically() -> None:
    ref = capture("sim://f?seed=1")
    a = capture("sim://f?seed=1&fault.drop=0.01")
    b = capture("sim://f?seed=1&fault.drop=0.01")
    assert a == b
    lost = len(ref) - len(a)
    assert lost == pytest.approx(0.01 * len(ref), rel=0.3)
    assert get_device("sim://f?seed=1&fault.drop=0.01").out_faults.dropped == lost
    assert capture("sim://f?seed=2&fault.drop=0.01") != a


def test_bit_flips_keep_length_change_bits() -> None:
    ref = np.frombuffer(capture("sim://f?seed=1"), dtype=np.uint8)
    got = np.frombuffer(capture("sim://f?seed=1&fault.flip=0.005"), dtype=np.uint8)
    assert len(got) == len(ref)
    diff = ref ^ got
    hit = np.flatnonzero(diff)
    assert len(hit) == pytest.approx(0.005 * len(ref), rel=0.4)
    assert all(bin(int(d)).count("1") == 1 for d in diff[hit])  # exactly one bit each


def test_garbage_bursts_insert_bytes_during_streams_only() -> None:
    ref = capture("sim://f?seed=1")
    got = capture("sim://f?seed=1&fault.garbage_rate=20&fault.garbage_len=4-8")
    extra = len(got) - len(ref)
    duration_s = N * 33.3 / 115200
    dev_bursts = extra / 6  # mean length 6
    assert dev_bursts == pytest.approx(20 * duration_s, rel=0.6)
    assert got.endswith(b"STATUS=DONE\r\n")  # the END line itself is outside the stream
    ser = open_sim("sim://idle?fault.garbage_rate=1000", timeout=0.5)
    assert ser.read(100) == b""  # nothing while idle
    assert cmd(ser, "PING") == "OK PONG"


def test_disconnect_after_bytes_and_reconnect() -> None:
    url = "sim://d?fault.disconnect_after=1000"
    ser = open_sim(url, timeout=1.0)
    assert cmd(ser, "ODR 3200") == "OK 3200"
    ser.write(b"STREAM 0\n")
    got = bytearray()
    with pytest.raises(serial.SerialException, match="disconnected"):
        while True:
            got += ser.read(300)
    assert len(got) + len(b"OK 3200\r\n") == 1000  # counted from the first byte sent
    ser.close()
    again = open_sim(url, timeout=1.0)  # the board kept running; reconnect and stop it
    again.write(b"STOP\n")
    tail = again.read(100_000)
    assert b"STATUS=STOPPED" in tail
    assert cmd(again, "ODR?") == "OK 3200"  # same board state
    assert len(again.read(5000)) == 0  # one-shot: no second disconnect


def test_device_reset_after_bytes() -> None:
    url = "sim://r?fault.reset_after=5000"
    ser = open_sim(url, timeout=1.0)
    cmd(ser, "ODR 3200")
    cmd(ser, "BAUD 230400")
    ser.baudrate = 230400
    ser.reset_input_buffer()
    assert cmd(ser, "PING") == "OK PONG"
    ser.write(b"STREAM 10000\n")
    data = bytearray()
    while chunk := ser.read(65536):
        data += chunk
    assert b"END" not in data  # the stream stopped with no END line
    assert len(data) < 5000
    ser.baudrate = 115200  # the board is back at its default baud and configuration
    assert cmd(ser, "CONF?").startswith("OK ODR=100 ")
    s = dict(kv.split("=") for kv in cmd(ser, "STAT?").split()[1:])
    assert s["FRAMES"] == "0" and s["CMDERR"] == "0"
    assert get_device(url).resets == 1


def test_device_reset_at_time() -> None:
    url = "sim://r?fault.reset_at=0.3"
    ser = open_sim(url, timeout=1.0)
    cmd(ser, "ODR 3200")
    ser.write(b"STREAM 5000\n")  # 1.45 s at 115200
    data = bytearray()
    while chunk := ser.read(65536):
        data += chunk
    frames = (len(data) - len(b"OK STREAM 5000\r\n")) // 3
    assert 900 < frames < 1100  # ~0.3 s of frames
    assert b"END" not in data
    assert cmd(ser, "ODR?") == "OK 100"


def test_unresponsive_device() -> None:
    ser = open_sim("sim://u?fault.unresponsive=1", timeout=0.5)
    ser.write(b"PING\n*IDN?\n")
    assert ser.read(100) == b""
    assert ser.in_waiting == 0


@pytest.mark.parametrize(("skew", "ok"), [(1.0, True), (-2.5, True), (5.0, False), (-4.0, False)])
def test_baud_skew(skew: float, ok: bool) -> None:
    ser = open_sim(f"sim://s?fault.baud_skew_pct={skew}", timeout=0.3)
    ser.write(b"PING\n")
    assert (ser.read(9) == b"OK PONG\r\n") == ok
    dev = get_device(f"sim://s?fault.baud_skew_pct={skew}")
    assert (dev.fw.counters.rxerr == 0) == ok


def test_skew_scales_mcu_rates() -> None:
    ser = open_sim("sim://s?fault.baud_skew_pct=1", timeout=1.0)
    ser.baudrate = 116352  # the host matches the fast board exactly
    cmd(ser, "ODR 3200")
    ser.write(b"STREAM 2000\n")
    data = bytearray()
    while chunk := ser.read(65536):
        data += chunk
    end = data[data.index(b"END"):].split(b"\r\n")[0].decode()
    f = dict(kv.split("=") for kv in end.split()[1:])
    # the MCU counts its own (fast) ticks: its frame rate looks nominal
    assert int(f["TICKS"]) == pytest.approx(2000 * 33.3 / 115200 * 1e6, rel=1e-4)


def test_faults_from_bench_config(tmp_path: Path) -> None:
    base = Path(__file__).resolve().parents[1] / "configs" / "paper_bench.yaml"
    data = yaml.safe_load(base.read_text(encoding="utf-8"))
    data["simulator"]["faults"] = {"unresponsive": True}
    cfg = tmp_path / "bench.yaml"
    cfg.write_text(yaml.safe_dump(data), encoding="utf-8")
    ser = open_sim(f"sim://c?config={cfg}", timeout=0.2)
    ser.write(b"PING\n")
    assert ser.read(10) == b""
    ser.close()
    # the URL overrides the config
    ser = open_sim(f"sim://c?config={cfg}&fault.unresponsive=0", timeout=0.2)
    assert cmd(ser, "PING") == "OK PONG"


def test_bytes_do_not_depend_on_read_chunking() -> None:
    url = "sim://c?seed=9&fault.drop=0.002&fault.flip=0.002&fault.garbage_rate=30"

    def grab(sizes: list[int]) -> bytes:
        reset_devices()
        ser = open_sim(url, timeout=1.0)
        cmd(ser, "ODR 3200")
        ser.write(b"STREAM 2000\n")
        out = bytearray()
        i = 0
        while chunk := ser.read(sizes[i % len(sizes)]):
            out += chunk
            i += 1
        ser.close()
        return bytes(out)

    big = grab([65536])
    assert grab([1, 7, 300, 4096, 2]) == big
    assert grab([3]) == big


def test_sensor_failure_mid_stream_ends_with_status_error() -> None:
    ser = open_sim("sim://e?fault.sensor_fail_at=0.5", timeout=1.0)
    cmd(ser, "ODR 3200")
    cmd(ser, "AXIS Z")  # 1 g: a data word of 0x0000 would mean "read after the failure"
    assert cmd(ser, "STREAM 10") == "OK STREAM 10"  # before the failure: a normal stream
    ser.read(30)
    assert ser.read_until(b"\n").strip().endswith(b"STATUS=DONE")
    ser.write(b"STREAM 0\n")
    data = bytearray()
    while chunk := ser.read(65536):
        data += chunk
    end = data[data.index(b"END "):].decode().split("\r\n")[0]
    f = dict(kv.split("=") for kv in end.split()[1:])
    assert f["STATUS"] == "ERROR"
    body = data[len(b"OK STREAM 0\r\n"):data.index(b"END ")]
    assert len(body) == 3 * int(f["FRAMES"])
    assert body[-3] == 0xCC and (body[-2], body[-1]) != (0, 0)  # read before the failure
    assert 1000 < int(f["FRAMES"]) < 1800  # ~0.5 s at 3459 frames/s, minus the setup
    s = dict(kv.split("=") for kv in cmd(ser, "STAT?").split()[1:])
    assert s["SENSOR"] == "MISSING"
    assert cmd(ser, "STREAM 5").startswith("ERR 105")
