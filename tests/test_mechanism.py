"""The comb-mechanism verdict from per-run metrics (unit level; the simulator end to end is in
tests/test_mechanism_sim.py)."""

from __future__ import annotations

import pytest

from benchctl.report.compute.mechanism import TORN_RATE_MIN, mechanism_verdict
from benchctl.report.model import RunReport


def _run(i: int, mode: str, comb: float | None, torn: int, frames: int = 100_000) -> RunReport:
    return RunReport(path=f"{i}.h5", run_id=f"r{i}", index=i, status="complete",
                     settings={"read_mode": mode},
                     metrics={"peak_spacing": comb, "torn_reads": torn, "frames": frames})


@pytest.mark.parametrize(
    "runs, verdict",
    [
        # interference: the comb persists with burst reads; torn reads only in pair mode
        ([_run(0, "pair", 5.0, 900), _run(1, "burst", 5.0, 0)], "interference"),
        ([_run(0, "pair", 5.0, 0), _run(1, "burst", 5.0, 0)], "interference"),
        # torn reads: no sample-PSD comb, torn reads vanish with burst reads
        ([_run(0, "pair", None, 900), _run(1, "burst", None, 0)], "torn reads"),
        # nothing at all
        ([_run(0, "pair", None, 0), _run(1, "burst", None, 0)], "no comb"),
        # pair only: the two cannot be told apart
        ([_run(0, "pair", 5.0, 900)], "undetermined"),
        ([_run(0, "pair", None, 0)], "no comb"),
        ([], "undetermined"),
    ],
)
def test_verdicts(runs, verdict) -> None:
    v = mechanism_verdict(runs)
    assert v.verdict == verdict, v.line()
    assert v.line().startswith(f"comb mechanism: {verdict} (")


def test_majority_and_thresholds() -> None:
    # one burst run of three with a comb is not "persists"
    runs = [_run(0, "pair", None, 900)] + [_run(i, "burst", 5.0 if i == 1 else None, 0)
                                           for i in (1, 2, 3)]
    assert mechanism_verdict(runs).verdict == "torn reads"
    # a torn rate just below the threshold is "no torn reads"
    below = int(TORN_RATE_MIN * 100_000) - 1
    runs = [_run(0, "pair", None, below), _run(1, "burst", None, 0)]
    assert mechanism_verdict(runs).verdict == "no comb"
    # failed runs do not vote: a failed burst run leaves pair mode alone -> undetermined
    bad = RunReport(path="x", run_id="x", index=9, status="failed", settings={"read_mode": "burst"})
    v = mechanism_verdict([_run(0, "pair", None, 900), bad])
    assert v.verdict == "undetermined"
    assert [m.read_mode for m in v.modes] == ["pair"]


def test_a_comb_unrelated_to_the_read_rate_is_no_evidence() -> None:
    """A burst-mode comb that is not at the read-synchronous spacing (a signal's harmonics,
    ``peak_spacing_read_sync`` = 0) does not make the verdict "interference"; it is listed."""
    pair = _run(0, "pair", None, 900)
    burst = _run(1, "burst", 7.5, 0)
    burst.metrics["peak_spacing_read_sync"] = 0
    v = mechanism_verdict([pair, burst])
    assert v.verdict == "torn reads", v.line()
    assert "+1 not at the read-synchronous spacing, not counted" in v.line()
    burst.metrics["peak_spacing_read_sync"] = 1
    assert mechanism_verdict([pair, burst]).verdict == "interference"
