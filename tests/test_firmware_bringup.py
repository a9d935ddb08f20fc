"""docs/firmware.md's bring-up checklist and calibrate section (README points there, issue 23
item 7) say what the commands they name do: every command and reply the checklist quotes is
sent to the SIL (on its crystal and on its HSI) and must come back as quoted; every
``benchctl calibrate`` command line in the section parses, its options exist, ``--plan``
prints the duration the section states, and calibrate on an HSI bench exits 3 writing nothing.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
import serial
from cli_helpers import run_cli
from test_firmware_support import REPO, make, require, sil_process

pytestmark = pytest.mark.firmware

DOC = REPO / "docs" / "firmware.md"
SECTION = "## Bring-up checklist and `benchctl calibrate`"


def _section() -> str:
    text = DOC.read_text(encoding="utf-8")
    assert SECTION in text, "the bring-up section is missing from docs/firmware.md"
    body = text.split(SECTION, 1)[1]
    return body.split("\n## ", 1)[0]


def _ask(ser: serial.Serial, line: str) -> str:
    ser.write(line.encode() + b"\n")
    return ser.readline().decode().strip()


#: (command, what the checklist says its reply holds): on the crystal (HSE) ...
HSE_REPLIES = [
    ("REG? 0x00", "OK 0xE6"),
    ("*IDN?", "DEVID=0xE6"),
    ("SPI 5000000", "OK 4500000"),
    ("*RST", "OK"),
    ("CONF?", "SPI=2250000 BAUD=115200"),
    ("STAT?", "CLK=HSE"),
]
#: ... and after the HSI fallback
HSI_REPLIES = [("*RST", "OK"), ("CONF?", "SPI=2000000 BAUD=115942"), ("STAT?", "CLK=HSI")]


def test_readme_points_to_the_section() -> None:
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    assert re.search(r"benchctl calibrate .*\(docs/firmware\.md\)", readme)
    assert _section().strip()


@pytest.mark.parametrize(("sil_args", "replies"), [((), HSE_REPLIES), (("--hsi",), HSI_REPLIES)])
def test_checklist_replies_are_what_the_firmware_says(
    tmp_path: Path, sil_args: tuple[str, ...], replies: list[tuple[str, str]]
) -> None:
    require("make", "cc")
    make("sil")
    doc = _section()
    for command, expected in replies:
        assert f"`{command}`" in doc, f"the checklist no longer names {command}"
        if expected != "OK":
            assert f"`{expected}`" in doc or expected in doc, f"the checklist lost {expected!r}"
    with sil_process(tmp_path, *sil_args) as link:
        ser = serial.Serial(str(link), 115200, timeout=2.0)
        try:
            for command, expected in replies:
                reply = _ask(ser, command)
                assert expected in reply.split(" ", 1)[-1] or reply == expected, (command, reply)
        finally:
            ser.close()


def _calibrate_commands(doc: str) -> list[list[str]]:
    return [shlex.split(m) for m in re.findall(r"`(benchctl calibrate [^`]*)`", doc)]


def test_calibrate_commands_parse_and_plan_states_its_duration(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = _section()
    commands = _calibrate_commands(doc)
    assert len(commands) >= 2, commands
    code, help_text, _ = run_cli(["calibrate", "--help"], capsys)
    assert code == 0
    for cmd in commands:
        for opt in (a for a in cmd[2:] if a.startswith("--")):
            assert opt in help_text, f"{' '.join(cmd)}: no option {opt}"
    for opt in ("--force", "--tolerance", "--plan", "--write"):
        assert opt in doc and opt in help_text
    # --plan on the bench the SIL section uses: the duration the checklist states
    code, _, err = run_cli(["calibrate", "--bench", str(REPO / "configs" / "sil.yaml"),
                            "--plan"], capsys)
    assert code == 0, err
    m = re.search(r"expected ≈ (\d+) s of wall time", err)
    assert m is not None, err
    assert f"≈ {m.group(1)} s of wall time with the defaults" in doc, m.group(0)


def test_calibrate_refuses_an_hsi_bench_as_documented(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    require("make", "cc")
    make("sil")
    doc = _section()
    assert "refuses it (exit 3, nothing written)" in doc
    out = tmp_path / "mybench.yaml"
    with sil_process(tmp_path, "--hsi", "--fast") as link:
        bench = tmp_path / "sil.yaml"
        bench.write_text((REPO / "configs" / "sil.yaml").read_text()
                         .replace("/tmp/benchctl-sil.tty", str(link)))
        code, _, err = run_cli(["calibrate", "--bench", str(bench), "--write", str(out)],
                               capsys)
    assert code == 3, err
    assert not out.exists()
    assert "HSI" in err and "nothing written" in err
