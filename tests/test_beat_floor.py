"""Beat and comb at the detector's floor (issue 19, finding 4): a comb whose fundamental is
finer than the comb PSD can examine is re-examined on a finer PSD, or reported unresolved —
never a harmonic printed as the beat.

The synthetic records come from this file's own generator (numpy sines in white noise); the
end-to-end cases are the issue's: the simulator's paper bench, ODR 3200 Hz, 103 600 baud
(true beat 0.6247 Hz, below the 8-bin floor of a 20 s or 30 s record's comb PSD, where the
old detector reported 1.25 Hz)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchctl.analysis import AnalysisSettings
from benchctl.analysis.beat.estimate import _not_found
from benchctl.analysis.beat.select import select_beat
from benchctl.analysis.comb.detect import detect_comb, fundamental_note, psd_peak_interval
from benchctl.analysis.comb.psd import comb_nperseg, comb_psd
from tests.sim_runs import paper_bench, sim_run

FS = 3200.0  # Hz
N20 = 64_000  # 20 s


def _comb(spacing: float, teeth: int, prom_db: float, seed: int, n: int = N20) -> np.ndarray:
    """White noise (one-sided PSD 1 g²/Hz) plus sines at k·spacing, k = 1 … teeth, each
    ``prom_db`` above the floor in the comb PSD of the record (Hann, ENBW 1.5 fs/nperseg)."""
    rng = np.random.default_rng(seed)
    nperseg = comb_nperseg(n, FS, None)
    y = math.sqrt(FS / 2.0) * rng.standard_normal(n)
    t = np.arange(n) / FS
    amp = math.sqrt(2.0 * 10.0 ** (prom_db / 10.0) * 1.5 * FS / nperseg)
    for k in range(1, teeth + 1):
        y += amp * np.sin(2.0 * np.pi * k * spacing * t + rng.uniform(0.0, 2.0 * np.pi))
    return y


@pytest.mark.parametrize("spacing", [0.4, 0.45])
@pytest.mark.parametrize("seed", [1, 2])
def test_a_fundamental_below_the_floor_is_found_on_a_finer_psd(spacing: float,
                                                                seed: int) -> None:
    """0.4 and 0.45 Hz combs in 20 s: 3.2 and 3.6 bins of the comb PSD (0.125 Hz), below what
    it can examine. The old detector reported 0.667, 0.533, 0.6 or 1.35 Hz unflagged; the
    comb PSD alone now flags its result, and the finer PSD (0.05 Hz) gives the fundamental."""
    y = _comb(spacing, 80, 12.0, seed)
    coarse = detect_comb(comb_psd(y, FS))
    if coarse.found:
        assert "fundamental unresolved" in coarse.flags
        assert fundamental_note(coarse) is not None
    c = psd_peak_interval(y, FS)
    assert c.found and "fundamental from a finer PSD" in c.flags
    assert c.spacing_hz == pytest.approx(spacing, abs=max(5 * (c.spacing_stderr_hz or 0), 1e-4))
    assert fundamental_note(c) is None


def test_a_resolved_fundamental_is_only_checked_on_the_finer_psd() -> None:
    """0.625 Hz teeth at 5 bins: the comb PSD finds Δ, the finer PSD confirms it; the coarse
    estimate (four averaged segments) is kept."""
    y = _comb(0.625, 40, 10.0, 0)
    c = psd_peak_interval(y, FS)
    assert c.found and c.spacing_hz == pytest.approx(0.625, rel=1e-3)
    assert "fundamental checked on a finer PSD" in c.flags
    assert "fundamental unresolved" not in c.flags and c.psd_n_segments == 4


def test_an_unresolved_comb_gives_no_beat_but_a_note() -> None:
    """The run's beat from the sample-PSD comb: withheld (None, not the comb's spacing) when
    the comb says its fundamental may be finer, with that as the note."""
    none = _not_found("no torn reads", 0, 62_000, 3111.0, None)
    s = AnalysisSettings()
    caveat = "the sample-PSD comb at 1.25 Hz may not be its fundamental"
    got = select_beat(None, none, (1.25, 0.002), 3111.0, 0.6247, 3110.4, s, 0, caveat)
    assert got["beat_hz"] is None and got["beat_source"] is None
    assert got["notes"] == (f"beat not measured: {caveat}",)
    ok = select_beat(None, none, (0.6249, 0.0003), 3111.0, 0.6247, 3110.4, s, 0, None)
    assert ok["beat_hz"] == 0.6249 and ok["beat_source"] == "signal"


def _check(beat: float | None, err: float | None, true: float, notes: tuple[str, ...]) -> None:
    """A beat is right within 4 of its standard errors (and 2e-4 relative), or absent with a
    note saying why; never the harmonic 2× the true beat."""
    if beat is None:
        assert any("not measured" in n or "may not be its fundamental" in n for n in notes)
        return
    assert err is not None and err > 0
    assert abs(beat - true) <= max(4.0 * err, 2e-4 * true), (beat, err, true)


@pytest.mark.slow
@pytest.mark.parametrize("seconds", [20.0, 30.0])
def test_burst_103600_baud_beat_is_not_its_harmonic(seconds: float) -> None:
    """The issue's demo case: burst reads (no torn events), the beat from the sample-PSD comb.
    The old pipeline printed 1.2494–1.2501 Hz unflagged against a true 0.6247 Hz."""
    for seed in (0, 1):
        ra, truth, _, _ = sim_run(paper_bench(), odr=3200, baud=103600, mode="burst", axis="y",
                                  seconds=seconds, seed=seed)
        assert truth.beat_hz == pytest.approx(0.6247, abs=1e-4)
        _check(ra.beat_hz, ra.beat_stderr_hz, truth.beat_hz, ra.notes)
        comb = ra.recording.comb
        if comb.found:
            assert abs(comb.spacing_hz / truth.beat_hz - 2.0) > 0.05, (seed, comb.spacing_hz)


@pytest.mark.slow
def test_pair_103600_baud_peak_spacing_is_the_beat() -> None:
    """campaigns/baud_sweep.yaml's 103 600 baud run (pair reads, 20 s): the sample-PSD comb
    (the report's ``peak_spacing``) was 1.2499 Hz = 2Δ; it is now Δ, and agrees with the
    torn-event beat."""
    ra, truth, _, _ = sim_run(paper_bench(), odr=3200, baud=103600, mode="pair", axis="y",
                              seconds=20.0, seed=0)
    comb = ra.recording.comb
    assert comb.found and comb.spacing_stderr_hz
    assert abs(comb.spacing_hz - truth.beat_hz) <= max(4 * comb.spacing_stderr_hz, 1e-4)
    assert ra.comb_agrees is True
