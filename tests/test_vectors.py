"""Every protocol transcript in tests/vectors/ against a fresh simulated board."""

from __future__ import annotations

from pathlib import Path

import pytest
from vector_runner import parse_vector, run_vector

from benchctl.sim.testing import open_sim

VECTORS = sorted((Path(__file__).parent / "vectors").glob("*.txt"))


def test_vectors_exist() -> None:
    assert len(VECTORS) >= 6


@pytest.mark.parametrize("path", VECTORS, ids=[p.stem for p in VECTORS])
def test_vector_on_sim(path: Path) -> None:
    ser = open_sim("sim://vectors", fresh=True)
    try:
        assert run_vector(ser, path, line_timeout_s=2.0) == len(parse_vector(path))
    finally:
        ser.close()


@pytest.mark.parametrize("path", VECTORS, ids=[p.stem for p in VECTORS])
def test_vector_on_paper_bench(path: Path) -> None:
    cfg = Path(__file__).resolve().parents[1] / "configs" / "paper_bench.yaml"
    ser = open_sim(f"sim://paper?config={cfg}&seed=3", fresh=True)
    try:
        run_vector(ser, path)
    finally:
        ser.close()


def test_runner_reports_line_number_on_mismatch(tmp_path: Path) -> None:
    bad = tmp_path / "bad.txt"
    bad.write_text("# comment\n> PING\n< OK PING\n", encoding="utf-8")
    ser = open_sim("sim://vectors", fresh=True)
    try:
        with pytest.raises(AssertionError, match=r"bad\.txt:3: .*'OK PONG'"):
            run_vector(ser, bad)
    finally:
        ser.close()


def test_runner_detects_missing_reply(tmp_path: Path) -> None:
    bad = tmp_path / "silent.txt"
    bad.write_text(">\n< OK\n", encoding="utf-8")  # an empty line gets no reply
    ser = open_sim("sim://vectors", fresh=True)
    try:
        with pytest.raises(AssertionError, match=r"silent\.txt:2: .*timeout"):
            run_vector(ser, bad, line_timeout_s=0.5)
    finally:
        ser.close()


def test_runner_rejects_unknown_step(tmp_path: Path) -> None:
    bad = tmp_path / "junk.txt"
    bad.write_text("? what\n", encoding="utf-8")
    with pytest.raises(ValueError, match=r"junk\.txt:1"):
        parse_vector(bad)
