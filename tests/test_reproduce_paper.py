"""The published ODR/baud table, reproduced end to end on the calibrated simulated bench.

``benchctl run campaigns/odr_sweep.yaml --out TMP`` (configs/paper_bench.yaml, sim://) and then
``benchctl report TMP --check``; report.json must hold the published figures within 2 % (the
paper's actual update rate is its formula payload / (24 x repeats): ``actual_update_rate``),
and the campaign's ``expect:`` block (the same table) must be met, every entry ``ok``. The
headline ``update_rate`` (phase-connected fit) is the bench's true update rate, 0.972 x ODR
(configs/paper_bench.yaml's clock factor), within 1e-6 and 5 of its standard errors:

=========  ======  =================  =======  ===================
ODR (Hz)   baud    payload bits/s     repeats  actual update (Hz)
=========  ======  =================  =======  ===================
25         57600   ≈ 42000            72       24.31
25         19200   ≈ 14000            24       24.31
100        19200   ≈ 14000            6        97.22
=========  ======  =================  =======  ===================
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import benchctl
from benchctl.analysis import AnalysisSettings

REPO = Path(__file__).resolve().parents[1]
PUBLISHED = {  # (odr, baud) -> (payload bits/s, repeats, actual update rate Hz)
    (25.0, 57600): (42000.0, 72, 24.31),
    (25.0, 19200): (14000.0, 24, 24.31),
    (100.0, 19200): (14000.0, 6, 97.22),
}


def _benchctl(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "benchctl", *args], cwd=REPO,
                          capture_output=True, text=True, timeout=300, check=False)


@pytest.mark.slow
def test_odr_sweep_reproduces_the_published_table(tmp_path: Path) -> None:
    out = tmp_path / "results"
    run = _benchctl("run", "campaigns/odr_sweep.yaml", "--out", str(out))
    assert run.returncode == 0, run.stderr[-3000:]
    rep = _benchctl("report", str(out), "--jobs", "2", "--check")
    assert rep.returncode == 0, rep.stdout[-3000:] + rep.stderr[-3000:]
    assert "check: passed (0 limits x 3 runs, 9 expected values met)" in rep.stdout
    run_dir = (out / "odr_sweep" / "latest").resolve()
    doc = json.loads((run_dir / "report.json").read_text(encoding="utf-8"))
    assert (run_dir / "report.html").stat().st_size > 10_000
    assert len((run_dir / "summary.csv").read_text("utf-8").splitlines()) == 4
    seen = set()
    for r in doc["runs"]:
        key = (r["settings"]["odr_hz"], r["settings"]["usart_baud"])
        bits, repeats, rate = PUBLISHED[key]
        m = {k: v["value"] for k, v in r["metrics"].items()}
        assert r["status"] == "complete" and r["raw_matches_stored"] is True
        assert m["payload_rate"] == pytest.approx(bits, rel=0.02), key
        assert m["repeats"] == pytest.approx(repeats, rel=0.02), key
        assert m["actual_update_rate"] == pytest.approx(rate, rel=0.02), key
        headline = r["metrics"]["update_rate"]
        assert headline["unit"] == "Hz" and headline["uncertainty"] == "stderr"
        truth = 0.972 * key[0]
        assert headline["value"] == pytest.approx(truth, rel=1e-6), key
        assert abs(headline["value"] - truth) <= 5 * headline["stderr"], key
        low, high = r["metrics"]["actual_update_rate"]["low"], r["metrics"]["actual_update_rate"][
            "high"]  # the bound of the integer-repeat formula holds the true rate
        assert low < truth < high, key
        seen.add(key)
    assert seen == set(PUBLISHED)
    # the campaign's expect: block carries the same table; every expectation is met
    by_run = {r["index"]: (r["settings"]["odr_hz"], r["settings"]["usart_baud"])
              for r in doc["runs"]}
    got = {(by_run[e["index"]], e["metric"]): e for e in doc["expectations"]}
    assert len(doc["expectations"]) == len(got) == 9
    for key, (bits, repeats, rate) in PUBLISHED.items():
        for metric, value in (("payload_rate", bits), ("repeats", repeats),
                              ("actual_update_rate", rate)):
            e = got[(key, metric)]
            assert e["ok"] is True and e["expected"] == value, (key, e)
            assert abs(e["difference_pct"]) <= 2 and e["tolerance_pct"] == 2
            assert e["measured"] == pytest.approx(value, rel=0.02)
    # odr_sweep.yaml has no analysis: section, so the report used the library defaults
    assert doc["analysis_settings"] == AnalysisSettings().model_dump(mode="json")
    assert doc["versions"]["benchctl"] == benchctl.__version__


def test_campaign_runs_while_the_machine_wide_lock_is_held(tmp_path: Path) -> None:
    """Another process holding the paper bench in the machine-wide lock directory does not
    disturb the test suite (each test has its own BENCHCTL_LOCK_DIR, tests/conftest.py)."""
    import os

    from benchctl.bench import locking
    from benchctl.campaign.load import load_campaign, resolve_bench

    bench = resolve_bench(load_campaign(REPO / "campaigns" / "smoke.yaml"))
    private = os.environ.pop("BENCHCTL_LOCK_DIR")
    try:
        machine_wide = locking.lock_dir()
        with locking.acquire(bench.resolved_url(), bench.name, directory=machine_wide):
            os.environ["BENCHCTL_LOCK_DIR"] = private
            run = _benchctl("run", "campaigns/smoke.yaml", "--out", str(tmp_path / "r"))
    finally:
        os.environ["BENCHCTL_LOCK_DIR"] = private
    assert run.returncode == 0, run.stderr[-2000:]
