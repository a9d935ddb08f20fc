"""The comb-mechanism verdict on the simulator, end to end (analysis -> report metrics ->
verdict), as campaigns/mechanism.yaml runs it: pair vs burst reads at three bauds, axis y.
With the paper profile's read-synchronous interference the verdict is "interference"; with
it off, "torn reads"."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from benchctl.bench.config import BenchConfig
from benchctl.report.compute.mechanism import mechanism_verdict
from benchctl.report.compute.outcome import from_run_analysis
from benchctl.report.model import RunReport
from tests.sim_runs import paper_bench as _bench
from tests.sim_runs import sim_run

REPO = Path(__file__).resolve().parents[1]
CAMPAIGN = yaml.safe_load((REPO / "campaigns" / "mechanism.yaml").read_text())


def _report(bench: BenchConfig, index: int, baud: int, mode: str) -> RunReport:
    sw = CAMPAIGN["sweep"]
    ra, _, _, s = sim_run(bench, odr=sw["odr_hz"], baud=baud, mode=mode, axis=sw["axis"],
                          spi=sw["spi_hz"], seconds=CAMPAIGN["capture"]["duration_s"],
                          seed=index)
    out = from_run_analysis(ra)
    return RunReport(path=f"{index}.h5", run_id=f"r{index}", index=index, status="complete",
                     settings={"read_mode": mode, "usart_baud": baud},
                     metrics={**out.metrics, "frames": int(s.size)})


@pytest.mark.slow
@pytest.mark.parametrize("coupling, verdict", [(True, "interference"), (False, "torn reads")])
def test_mechanism_campaign_verdict_on_the_simulator(coupling: bool, verdict: str) -> None:
    bench = _bench(coupling)
    runs = [_report(bench, i, baud, mode)
            for i, (baud, mode) in enumerate((b, m) for b in CAMPAIGN["sweep"]["usart_baud"]
                                             for m in CAMPAIGN["sweep"]["read_mode"])]
    v = mechanism_verdict(runs)
    assert v.verdict == verdict, v.line()
    burst = next(m for m in v.modes if m.read_mode == "burst")
    assert burst.median_torn_per_frame == 0.0  # burst reads never tear
