"""transport.open_port / open_url and the `ports` / `probe` commands."""

from __future__ import annotations

import sys
import textwrap
from pathlib import Path

import pytest
import serial
from typer.testing import CliRunner

import benchctl.bench.transport as transport
from benchctl.bench.config import BenchConfig, PortConfig
from benchctl.cli import app
from benchctl.errors import EXIT_BENCH_UNAVAILABLE, BenchUnavailable


def test_entry_point_packages_are_registered() -> None:
    assert "benchctl.sim" in transport.handler_packages()
    transport.register_handlers()
    assert "benchctl.sim" in serial.protocol_handler_packages


def test_open_port_uses_bench_settings() -> None:
    bench = BenchConfig(port=PortConfig(url="loop://", baudrate=57600, timeout_s=0.3,
                                        write_timeout_s=0.4))
    ser = transport.open_port(bench)
    try:
        assert ser.is_open
        assert ser.baudrate == 57600 and ser.timeout == 0.3 and ser.write_timeout == 0.4
        ser.write(b"abc")
        assert ser.read(3) == b"abc"
    finally:
        ser.close()


def test_default_host_baud_is_the_profile_default() -> None:
    ser = transport.open_port(BenchConfig(port=PortConfig(url="loop://")))
    assert ser.baudrate == 115200
    ser.close()


def test_missing_device_is_one_line_bench_unavailable(tmp_path: Path) -> None:
    url = str(tmp_path / "ttyUSB9")
    with pytest.raises(BenchUnavailable) as info:
        transport.open_port(BenchConfig(port=PortConfig(url=url)))
    msg = str(info.value)
    assert url in msg and "No such file" in msg and "\n" not in msg
    assert info.value.exit_code == EXIT_BENCH_UNAVAILABLE


def test_unknown_scheme() -> None:
    with pytest.raises(BenchUnavailable, match=r"cannot open port nope://x: .*'nope' not known"):
        transport.open_url("nope://x", baudrate=9600, timeout_s=0.1, write_timeout_s=0.1)


def _make_pkg(root: Path, name: str, module: str, body: str) -> None:
    pkg = root / name
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / f"{module}.py").write_text(textwrap.dedent(body))


def test_broken_handler_import_error_is_visible(tmp_path: Path, monkeypatch) -> None:
    _make_pkg(tmp_path, "brokenhandlers", "protocol_brk", "import a_module_that_is_not_there\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(transport, "handler_packages", lambda: ["brokenhandlers"])
    with pytest.raises(BenchUnavailable) as info:
        transport.open_url("brk://x", baudrate=9600, timeout_s=0.1, write_timeout_s=0.1)
    msg = str(info.value)
    assert "brokenhandlers.protocol_brk" in msg
    assert "a_module_that_is_not_there" in msg
    # pyserial alone would only have said "protocol 'brk' not known"
    serial.protocol_handler_packages.append("brokenhandlers")
    try:
        with pytest.raises(ValueError, match="not known"):
            serial.serial_for_url("brk://x")
    finally:
        serial.protocol_handler_packages.remove("brokenhandlers")
        sys.modules.pop("brokenhandlers", None)


def test_working_third_party_handler(tmp_path: Path, monkeypatch) -> None:
    _make_pkg(tmp_path, "goodhandlers", "protocol_echo",
              "from serial.urlhandler.protocol_loop import Serial as _Loop\n\n"
              "class Serial(_Loop):\n"
              "    def from_url(self, url):\n"
              "        return super().from_url('loop://')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(transport, "handler_packages", lambda: ["goodhandlers"])
    ser = transport.open_url("ECHO://anything", baudrate=9600, timeout_s=0.1,
                             write_timeout_s=0.1)
    ser.write(b"hi")
    assert ser.read(2) == b"hi"
    ser.close()


def test_ports_command_lists_and_explains_urls() -> None:
    result = CliRunner().invoke(app, ["ports"])
    assert result.exit_code == 0, result.output
    assert "rfc2217://" in result.output and "sim://" in result.output
    result = CliRunner().invoke(app, ["ports", "--json"])
    assert result.exit_code == 0 and '"ports"' in result.output


def test_probe_nothing_answers_exits_3() -> None:
    from benchctl.cli import main

    sys_argv = sys.argv
    sys.argv = ["benchctl", "probe", "--port", "loop://", "--timeout", "0.2"]
    try:
        with pytest.raises(SystemExit) as info:
            main()
    finally:
        sys.argv = sys_argv
    assert info.value.code == 3


def test_probe_missing_port_exits_3(tmp_path: Path, capsys) -> None:
    from benchctl.cli import main

    sys_argv = sys.argv
    sys.argv = ["benchctl", "probe", "--port", str(tmp_path / "nothing")]
    try:
        with pytest.raises(SystemExit) as info:
            main()
    finally:
        sys.argv = sys_argv
    assert info.value.code == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot open port" in err


def test_probe_a_simulated_board() -> None:
    result = CliRunner().invoke(app, ["probe", "--port", "sim://probe_test", "--json"])
    assert result.exit_code == 0, result.output
    import json

    info = json.loads(result.output)
    assert info["identity"]["devid"] == "0xE6" and info["identity"]["sensor_ok"] is True
    assert info["conf"]["BAUD"] == "115200" and "FRAMES" in info["stat"]
    result = CliRunner().invoke(app, ["probe", "--port", "sim://probe_test"])
    assert result.exit_code == 0
    assert "firmware" in result.output and "DEVID=0xE6 OK" in result.output


def test_probe_unresponsive_board_exits_3(capsys) -> None:
    from benchctl.cli import main

    sys_argv = sys.argv
    sys.argv = ["benchctl", "probe", "--port", "sim://probe_dead?fault.unresponsive=1",
                "--timeout", "0.2"]
    try:
        with pytest.raises(SystemExit) as info:
            main()
    finally:
        sys.argv = sys_argv
    assert info.value.code == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no benchctl device answers" in err


def test_probe_a_bench_config(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``probe --bench CONFIG`` probes the config's port at its baud (issue 21)."""
    import json

    from cli_helpers import run_cli

    repo = Path(__file__).resolve().parents[1]
    sim = str(repo / "configs" / "sim.yaml")
    code, out, err = run_cli(["probe", "--bench", sim, "--json"], capsys)
    assert code == 0, err
    info = json.loads(out)
    assert info["url"] == "sim://" and info["baud"] == 115200
    assert info["identity"]["devid"] == "0xE6"
    for args in ([], ["--port", "sim://", "--bench", sim]):
        code, _, err = run_cli(["probe", *args], capsys)
        assert code == 2 and err.strip().splitlines() == [
            "benchctl: probe: give exactly one of --port URL or --bench CONFIG"]
    code, _, err = run_cli(["probe", "--bench", str(tmp_path / "nope.yaml")], capsys)
    assert code == 2 and "nope.yaml: file not found" in err
