"""Pipeline pieces: finding results, re-decoding raw bytes, the time base."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from test_report_fixtures import make_results_dir, make_run_file

from benchctl.acquire.runfile import read_run
from benchctl.errors import ConfigError
from benchctl.report.compute import batch, decode


def test_decode_and_verify_matches_stored(tmp_path: Path) -> None:
    p = make_run_file(tmp_path / "0000_a.h5", n_frames=50_000)
    run = read_run(p)
    dec = decode.decode_and_verify(p, run.n_samples)
    assert dec.matches_stored
    assert dec.frames == 50_000 and dec.sync_losses == 0
    np.testing.assert_array_equal(dec.samples, run.samples)
    assert "identical to the stored samples" in dec.check


def test_decode_and_verify_small_blocks_and_corruption(tmp_path: Path, monkeypatch) -> None:
    p = make_run_file(tmp_path / "0000_a.h5", n_frames=30_000, corrupt_sample=12_345)
    monkeypatch.setattr(decode, "DECODE_BLOCK_BYTES", 3001)  # blocks cut frames apart
    run = read_run(p)
    dec = decode.decode_and_verify(p, run.n_samples)
    assert not dec.matches_stored
    assert "differ from the stored samples at sample 12345" in dec.check
    # the analysis input is the re-decoded value, not the corrupted stored one
    assert dec.samples[12_345] == run.samples[12_345] ^ 0x10


def test_discover_keeps_complete_runs_and_unfinished_attempts(tmp_path: Path) -> None:
    d = make_results_dir(tmp_path, [
        {"n_frames": 1000},
        {"n_frames": 1000, "status": "failed", "error": "timeout"},
    ])
    runs = d / "runs"
    # a retried run: failed attempt 1, then complete
    make_run_file(runs / "0002_r002.attempt1.failed.h5", n_frames=10, index=2, run_id="r002",
                  status="failed", error="x")
    make_run_file(runs / "0002_r002.h5", n_frames=1000, index=2, run_id="r002")
    make_run_file(runs / "0001_r001.attempt2.failed.h5", n_frames=10, index=1, run_id="r001",
                  status="failed", error="second")
    names = [p.name for p in batch.discover_run_files(d)]
    assert names == ["0000_r000.h5", "0001_r001.attempt2.failed.h5", "0002_r002.h5"]


def test_resolve_results_dir_variants(tmp_path: Path) -> None:
    d = make_results_dir(tmp_path / "results", [{"n_frames": 100}], campaign="c1")
    assert batch.resolve_results_dir(d) == d
    assert batch.resolve_results_dir(tmp_path / "results" / "c1") == d.resolve()
    assert batch.resolve_results_dir(tmp_path / "results").resolve() == d.resolve()
    cwd = os.getcwd()
    try:
        os.chdir(tmp_path)
        assert batch.resolve_results_dir(None).resolve() == d.resolve()
    finally:
        os.chdir(cwd)


@pytest.mark.parametrize("kind", ["missing", "file", "empty"])
def test_resolve_results_dir_errors(tmp_path: Path, kind: str) -> None:
    target = tmp_path / "x"
    if kind == "file":
        target.write_text("hi")
    elif kind == "empty":
        target.mkdir()
    with pytest.raises(ConfigError) as exc:
        batch.resolve_results_dir(target)
    assert str(target) in str(exc.value)
    assert "\n" not in str(exc.value)


def test_campaign_analysis_section() -> None:
    assert batch.campaign_analysis_section("name: a\nanalysis:\n  x: 1\n") == {"x": 1}
    assert batch.campaign_analysis_section("name: a\n") == {}
    assert batch.campaign_analysis_section(": : :\n  - [") == {}


def test_jobs_must_be_positive() -> None:
    with pytest.raises(ConfigError, match="--jobs"):
        batch.analyse_files([], jobs=0)


@pytest.mark.parametrize("glitch_at", [None, 3 * 1000 + 1, 3 * 25_000 + 2])
def test_two_process_decode_equals_one_pass(tmp_path: Path, monkeypatch,
                                            glitch_at: int | None) -> None:
    """Halves decoded in two processes join exactly, or the one-pass decode is used."""
    import h5py

    from benchctl.bench.protocol import decode_frames

    p = make_run_file(tmp_path / "0000_a.h5", n_frames=40_000)
    if glitch_at is not None:  # a lost byte: a sync loss in the first or the second half
        with h5py.File(p, "r+") as f:
            raw = f["raw/bytes"][...]
            f["raw/bytes"][glitch_at:-1] = raw[glitch_at + 1:]
            f["raw/bytes"][-1] = 0
    monkeypatch.setattr(decode, "PARALLEL_DECODE_MIN_BYTES", 1000)
    monkeypatch.setattr(decode, "DECODE_BLOCK_BYTES", 9000)
    n = read_run(p).n_samples
    with h5py.File(p) as f:
        ref = decode_frames(f["raw/bytes"][...])
    two = decode.decode_and_verify(p, n, workers=2)
    one = decode.decode_and_verify(p, n, workers=1)
    np.testing.assert_array_equal(two.samples, ref.samples)
    np.testing.assert_array_equal(one.samples, ref.samples)
    assert (two.frames, two.sync_losses, two.discarded_bytes) == (
        ref.stats.frames, ref.stats.sync_losses, ref.stats.discarded_bytes)
    assert two.check == one.check
    assert two.matches_stored is (glitch_at is None)
    assert (ref.stats.sync_losses > 0) is (glitch_at is not None)


def test_damaged_raw_dataset_is_listed_not_raised(tmp_path: Path, monkeypatch) -> None:
    p = make_run_file(tmp_path / "0000_a.h5", n_frames=5000)

    def broken(*_a, **_k):
        raise OSError("Can't read data (inflate() failed)")

    monkeypatch.setattr(batch, "decode_and_verify", broken)
    rep = batch.analyse_file(str(p), {})
    assert not rep.ok and rep.status == "complete"
    assert rep.error == "not analysed: OSError: Can't read data (inflate() failed)"
