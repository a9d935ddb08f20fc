"""Each Welch PSD of a record is computed once (benchctl.analysis.spectrum.shared), and the
numbers are those of the PSD functions called on their own."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from test_report_fixtures import synth_frames

from benchctl.analysis import AnalysisSettings, analyze_run
from benchctl.analysis import pipeline as pipeline_mod
from benchctl.analysis.beat.torn import RepairedSource, torn_indices
from benchctl.analysis.comb.detect import detect_comb
from benchctl.analysis.comb.psd import comb_psd
from benchctl.analysis.spectrum import shared
from benchctl.analysis.spectrum import welch as welch_mod

FRAME_HZ, UPDATE_HZ, N = 3151.8, 3110.4, 60_000
LSB_PER_G = 256.0


@pytest.fixture
def calls(monkeypatch: pytest.MonkeyPatch) -> dict[str, list[Any]]:
    """Every welch_psd call (source type, source id, nperseg) and every record mean taken."""
    seen: dict[str, list[Any]] = {"psd": [], "mean": []}
    real_psd, real_mean = welch_mod.welch_psd, welch_mod.source_mean

    def psd(source: Any, fs: float, **kw: Any) -> Any:
        seen["psd"].append((type(source).__name__, id(source), int(kw["nperseg"])))
        return real_psd(source, fs, **kw)

    def mean(source: Any, chunk: int) -> float:
        seen["mean"].append(id(source))
        return real_mean(source, chunk)

    for mod in (shared, pipeline_mod):
        monkeypatch.setattr(mod, "welch_psd", psd)
    for mod in (shared, welch_mod):
        monkeypatch.setattr(mod, "source_mean", mean)
    return seen


def _run(settings: AnalysisSettings | None = None) -> tuple[Any, np.ndarray]:
    s = synth_frames(N, frame_rate=FRAME_HZ, update_rate=UPDATE_HZ, noise_lsb=3.0,
                     torn_fraction=0.02)
    ra = analyze_run(s, lsb_per_g=LSB_PER_G, frames=N, ticks=round(N / FRAME_HZ * 1e6),
                     tick_hz=1e6, nominal_odr_hz=3200.0, settings=settings)
    return ra, s


def test_every_psd_of_a_run_is_computed_once(calls: dict[str, list[Any]]) -> None:
    ra, _ = _run()
    assert ra.torn.count >= 20 and ra.torn_psd is not None  # all five PSDs are needed
    psds = calls["psd"]
    assert len(psds) == len({(i, n) for _, i, n in psds}) == 5
    kinds = sorted((k, n) for k, _, n in psds)
    comb_n = max(n for k, n in kinds if k == "ndarray")
    assert comb_n != 16384  # the comb search needs its own resolution here
    assert kinds == sorted([("RepairedSource", 16384), ("RepairedSource", comb_n),
                            ("ndarray", 16384), ("ndarray", comb_n),
                            ("TornEventSource", 16384)])
    # the record's mean (Welch's detrend) once per record, not once per PSD
    assert len(calls["mean"]) == len(set(calls["mean"])) == 3


def test_comb_and_analysis_share_one_psd_when_resolutions_agree(
        calls: dict[str, list[Any]]) -> None:
    s = AnalysisSettings(comb_max_nperseg=16384)  # comb segment = analysis segment
    ra, samples = _run(s)
    per_record = [n for k, _, n in calls["psd"] if k == "RepairedSource"]
    assert per_record == [16384]
    assert [n for k, _, n in calls["psd"] if k == "ndarray"] == [16384]
    # the numbers are those of the PSD and comb functions called on their own
    src = RepairedSource(samples, torn_indices(samples, s.chunk_samples))
    alone = welch_mod.welch_psd(src, ra.frame_rate_hz, scale=1 / LSB_PER_G, nperseg=16384)
    np.testing.assert_array_equal(ra.recording.psd.psd_g2_hz, alone.psd_g2_hz)
    ref = detect_comb(comb_psd(src, ra.frame_rate_hz, scale=1 / LSB_PER_G, max_nperseg=16384),
                      alpha=s.comb_alpha, min_teeth=s.comb_min_teeth, max_teeth=s.comb_max_teeth)
    got = ra.recording.comb
    assert (got.found, got.spacing_hz, got.spacing_stderr_hz, got.flags) == (
        ref.found, ref.spacing_hz, ref.spacing_stderr_hz, ref.flags)
