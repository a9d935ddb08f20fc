"""Where a read-synchronous comb sits in the sample PSD (benchctl.analysis.comb.expect), checked
on numbers and against the simulator, which models the interference physically (a pulse per
read cycle sampled at the sensor's update instants), not with this formula."""

from __future__ import annotations

import pytest

from benchctl.analysis.comb.expect import check_comb, expected_comb_spacing_hz
from tests.sim_runs import paper_bench, sim_run


@pytest.mark.parametrize("f_u, f_r, delta, c", [
    (97.2, 576.5766, 6.6234, 6),        # oversampled: |f_r - 6 f_u|, not the beat (f_u)
    (3110.4, 3124.5118, 14.1118, 1),    # near synchronism: the beat |f_u - f_r|
    (3110.4, 1729.7297, 349.0594, 1),   # skip regime far from it: |f_u - 2 f_r|
    (1555.2, 1729.7297, 174.5297, 1),   # just oversampled: n = 1
])
def test_expected_spacing(f_u: float, f_r: float, delta: float, c: int) -> None:
    got, mult = expected_comb_spacing_hz(f_u, f_r)
    assert got == pytest.approx(delta, abs=2e-4) and mult == c


def test_relations_are_named() -> None:
    f_u, f_r = 3110.4, 2305.0766
    delta = expected_comb_spacing_hz(f_u, f_r)[0]  # 805.32
    ok = check_comb(delta * 1.001, None, f_u, 1.0, f_r, 0.02)
    assert ok.agrees and ok.note is None and ok.read_synchronous
    fold = check_comb(abs(3 * delta - f_r), 0.01, f_u, 0.1, f_r, 0.02)
    assert not fold.agrees and fold.read_synchronous
    assert fold.relation is not None and fold.relation.startswith("|3·Δ − 1·f_frame|")
    f_u2, f_r2 = 3110.4, 6907.866
    d2 = expected_comb_spacing_hz(f_u2, f_r2)[0]  # 687.07
    up = check_comb(abs(4 * d2 - f_u2), 0.01, f_u2, 0.05, f_r2, 0.02)
    assert up.relation is not None and up.relation.startswith("|4·Δ − 1·f_update|")
    sub = check_comb(6.6234 / 3, 1e-4, 97.2, 1e-4, 576.5766, 0.02)
    assert sub.relation is not None and sub.relation.startswith("1/3·Δ")
    other = check_comb(51.3, 1e-4, 388.8, 1e-6, 3459.46, 0.02)  # Δ = 39.74 Hz
    assert other.read_synchronous is False and other.note is not None
    assert "not related to it by a fold of order ≤ 260, 1/m of one (m ≤ 5) or a small ratio" \
        in other.note
    vague = check_comb(51.3, 1e-3, 97.2, 0.2, 576.5766, 0.02)  # f_u known to ±0.2 Hz only
    assert vague.read_synchronous is None and vague.note is not None
    assert "cannot be told from a coincidence" in vague.note


def _analyse(odr: float, baud: int, mode: str = "burst", axis: str = "x"):  # type: ignore[no-untyped-def]
    ra, truth, _, _ = sim_run(paper_bench(), odr=odr, baud=baud, mode=mode, axis=axis, seed=1)
    return ra, truth


@pytest.mark.parametrize("odr, baud", [(400, 115200), (200, 115200), (800, 230400)])
def test_oversampled_interference_comb_is_at_the_read_synchronous_spacing(
        odr: float, baud: int) -> None:
    """Reads oversample: the simulated interference comb is at |f_r − n·f_u| (39.7, 39.7,
    90.5 Hz), while the beat by its definition is f_u (388.8, 194.4, 777.6 Hz)."""
    ra, truth = _analyse(odr, baud)
    delta = expected_comb_spacing_hz(truth.update_rate_hz, truth.frame_rate_hz)[0]
    comb = ra.recording.comb
    assert comb.found and comb.spacing_hz == pytest.approx(delta, rel=1e-3)
    assert ra.comb_agrees is True and ra.comb_expected_hz == pytest.approx(delta, rel=1e-5)
    assert ra.beat_hz == pytest.approx(truth.update_rate_hz, rel=1e-5)  # k = 0
    assert not any(n.startswith("sample-PSD comb spacing") for n in ra.notes)


def test_far_from_synchronism_a_folded_comb_is_named_not_taken_for_the_fundamental() -> None:
    """ODR 3200 @ 76800 baud: the teeth of Δ = |f_u − f_r| = 805 Hz fold about f_r/2 and
    every third lands on multiples of |3Δ − f_r| = 111 Hz, which the detector reports. Pair
    reads on y (torn events measure f_u precisely): the run names the fold and Δ. Burst reads
    (f_u only predicted, ±0.2 %): the run says the relation cannot be decided."""
    ra, truth = _analyse(3200, 76800, mode="pair", axis="y")
    delta = expected_comb_spacing_hz(truth.update_rate_hz, truth.frame_rate_hz)[0]
    assert ra.recording.comb.found
    assert ra.comb_agrees is False and ra.comb_read_synchronous is True
    note = next(n for n in ra.notes if n.startswith("sample-PSD comb spacing"))
    assert f"Δ = {delta:.6g} Hz" in note and "folded" in note
    rb, _ = _analyse(3200, 76800)
    assert rb.comb_agrees is False and rb.comb_read_synchronous is None
    note = next(n for n in rb.notes if n.startswith("sample-PSD comb spacing"))
    assert "cannot be told from a coincidence" in note


def test_a_signal_comb_is_not_read_synchronous() -> None:
    """No interference; the sensor sees a tone family 21, 42, … 210 Hz (8 mg each): the comb
    found (the detector flags its fundamental as ambiguous) is not related to the
    read-synchronous 39.74 Hz, and the run says so (``comb_read_synchronous`` False)."""
    tones = [{"frequency_hz": 21.0 * h, "amplitude_ug": 8000.0, "phase_rad": float(h)}
             for h in range(1, 11)]
    bench = paper_bench(coupling=False, white_ug_rthz=290.0, tones=tones)
    ra, _, _, _ = sim_run(bench, odr=400, baud=115200, mode="burst", axis="x", seed=2)
    assert ra.update_rate.observable
    assert ra.recording.comb.found
    assert ra.comb_agrees is False and ra.comb_read_synchronous is False
    assert any("not related to it by a fold of order" in n for n in ra.notes), ra.notes


def test_a_delta_known_too_poorly_is_not_compared() -> None:
    """Burst reads near synchronism with only the predicted update rate (±0.2 % = ±6.2 Hz at
    3110 Hz): a 0.62 Hz Δ cannot be told from 1.25 Hz, so no verdict either way."""
    chk = check_comb(1.25, 1e-4, 3110.4 + 0.62, 6.2, 3110.4, 0.02)
    assert chk.read_synchronous is None and chk.note is not None
    assert "cannot be compared" in chk.note


def test_torn_beat_with_unresolved_sign_still_gives_delta() -> None:
    """ODR 3200 @ 103600 baud, pair, 20 s (the demo's hardest run): the torn-event beat
    (0.625 Hz) is measured but its sign is not; Δ is that beat, and the sample-PSD comb (the
    detector's 1.25 Hz = 2Δ before it re-searched on a finer PSD) agrees with it."""
    ra, truth, _, _ = sim_run(paper_bench(), odr=3200, baud=103600, mode="pair", axis="y",
                              seconds=20, seed=0)
    assert ra.update_rate_beat_hz is None  # the sign was not resolved
    assert ra.comb_expected_hz == pytest.approx(truth.beat_hz, rel=1e-3)
    assert ra.comb_agrees is True
    assert not any(n.startswith("sample-PSD comb spacing") for n in ra.notes)


# ------------------------------------------------------------ issue 19, finding 5

F_R_57600 = 57600 / 33.3  # Hz, the frame rate at 57 600 baud (BRR exact: 1729.7297 Hz)


def test_a_sub_harmonic_of_a_folded_tooth_is_named() -> None:
    """ODR 3200 / 57 600: Δ = |f_u − 2 f_r| = 349.06 Hz; its 5th tooth folds to |5Δ − f_r| =
    15.568 Hz, the comb the simulator shows; 3.892 Hz (a quarter of it) was noted "not
    related" (only folds and p/q·Δ were tried). It is |5Δ − f_r|/4 to 1e-4."""
    f_u, f_r = 3110.4, F_R_57600
    delta = expected_comb_spacing_hz(f_u, f_r)[0]
    s = abs(5 * delta - f_r) / 4 * (1 + 1e-4)
    chk = check_comb(s, 2e-4, f_u, 9e-6, f_r, 0.02)
    assert chk.relation is not None and chk.relation.startswith("|5·Δ − 1·f_frame|/4")
    assert chk.read_synchronous is True


def test_delta_over_five_not_a_far_fold() -> None:
    """ODR 25 / 57 600 (odr_sweep.yaml, 120 s, pair, y): comb 0.885936 ± 1.1e-5 Hz, Δ =
    |f_r − 71 f_u| = 4.42969 Hz. It was explained as |77Δ − 14 f_u| (off by 0.37 %, inside an
    allowance of 77 × the error of Δ); it is Δ/5 to 1e-5, within its standard error."""
    f_u, f_r = 24.3000005, F_R_57600
    chk = check_comb(0.885936, 1.1e-5, f_u, 9e-6, f_r, 0.02)
    assert chk.relation is not None and chk.relation.startswith("1/5·Δ")
    assert "77" not in (chk.note or "")


def test_a_relation_must_fit_within_the_spacings_standard_error() -> None:
    """The old allowance added 0.2 % of the spacing to every relation: |5Δ − f_r| (15.5676 Hz
    at ODR 3200 / 57 600, known to 5e-5 Hz from the update rate) was named for a spacing
    0.15 % (23 standard errors) off it. Now a relation must fit within 3 combined standard
    errors; the search reaches far enough to call the spacing unrelated."""
    f_u, f_r = 3110.4, F_R_57600
    delta = expected_comb_spacing_hz(f_u, f_r)[0]
    fold = abs(5 * delta - f_r)
    assert check_comb(fold * (1 + 5e-5), 1e-3, f_u, 9e-6, f_r, 0.02).relation is not None
    chk = check_comb(fold * 1.0015, 1e-3, f_u, 9e-6, f_r, 0.02)
    assert chk.relation is None
    assert chk.read_synchronous is False and "not related" in (chk.note or "")


def test_a_harmonic_of_a_poorly_known_delta_is_named_conditionally() -> None:
    """103 600 baud, burst: the update rate is only predicted (±0.2 % = ±6.2 Hz), so Δ =
    0.625 Hz cannot be compared with the old detector's 1.2501 ± 0.002 Hz comb; the note
    names 2Δ of the central value (no verdict: read_synchronous stays None)."""
    chk = check_comb(1.2501, 0.00198, 3110.4, 6.22, 3111.025, 0.02)
    assert chk.read_synchronous is None
    assert chk.conditional_relation == "2/1·Δ"
    assert chk.note is not None and "cannot be compared" in chk.note
    assert "it is 2/1·Δ of its central value 0.625 Hz" in chk.note


def test_teeth_on_the_folded_lattice_are_named_and_random_teeth_are_not() -> None:
    """A comb fitted to teeth at folds |m·Δ − n·f_frame| (a spacing that is no single
    relation) is named by its teeth; teeth drawn uniformly below f_frame/2 are named in at most
    a few of 200 draws (the lattice check's chance level is 1e-3 per draw)."""
    import numpy as np

    f_u, f_r = 3110.4, 2305.0766
    delta = expected_comb_spacing_hz(f_u, f_r)[0]
    res = 0.01
    folds = sorted({abs(m * delta - round(m * delta / f_r) * f_r) for m in range(1, 13)})
    teeth = np.asarray(folds)
    spacing = 61.7  # a spacing fitted through them, itself related to nothing
    plain = check_comb(spacing, 1e-3, f_u, 0.01, f_r, 0.02)
    assert plain.relation is None
    named = check_comb(spacing, 1e-3, f_u, 0.01, f_r, 0.02, teeth_hz=teeth, resolution_hz=res)
    assert named.relation is not None and "read-synchronous lattice" in named.relation
    assert named.read_synchronous and named.decidable and not named.agrees
    rng = np.random.default_rng(3)
    false = 0
    for _ in range(200):
        rnd = np.sort(rng.uniform(0.0, f_r / 2, teeth.size))
        chk = check_comb(spacing, 1e-3, f_u, 0.01, f_r, 0.02, teeth_hz=rnd, resolution_hz=res)
        false += chk.relation is not None
    assert false <= 3, false
