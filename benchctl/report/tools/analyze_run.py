"""``benchctl analyze RUN.h5``: one run file analysed exactly like a run of the report."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from benchctl.acquire.runfile import read_run
from benchctl.report.compute import batch
from benchctl.report.compute.campaign_info import campaign_copy_for, load_campaign_info
from benchctl.report.compute.options import apply_overrides
from benchctl.report.metrics import METRICS
from benchctl.report.model import RunReport
from benchctl.report.render.html.filters import term_text
from benchctl.report.tables import fmt


def analyse_run_file(path: Path, sets: dict[str, Any] | None = None,
                     filters: Sequence[Any] = ()) -> RunReport:
    """Read (ConfigError on a foreign/corrupt file), validate its campaign's ``analysis:``
    settings (with the ``--set`` overrides ``sets`` and the ``--filter`` specs ``filters``
    appended), re-decode and analyse one run file."""
    run = read_run(path)
    info = load_campaign_info(campaign_copy_for(path), run.campaign_yaml, str(path))
    settings = apply_overrides(info.settings, sets or {}, filters)
    return batch.analyse_file(str(path), settings.model_dump(mode="json"))


def print_run(run: RunReport, stream: TextIO) -> None:
    """Metric lines of one run: ``name = value unit``, then peaks and fit terms."""
    print(f"run {run.run_id} (index {run.index}) status={run.status}", file=stream)
    if run.error:
        print(f"error: {run.error}", file=stream)
    if run.raw_check:
        print(run.raw_check, file=stream)
    for name, m in METRICS.items():
        v = run.metrics.get(name)
        if v is not None:
            unit = f" {m.unit}" if m.unit else ""
            print(f"{name} = {fmt(v, integer=m.integer)}{unit}", file=stream)
    if run.peaks_hz:
        print("peaks [Hz]: " + ", ".join(f"{p:.5g}" for p in run.peaks_hz), file=stream)
    for t in run.fit_terms:
        if t.value is not None:
            # an upper-bound term is named "X ≤": print "X ≤ v", not "X ≤ = v"
            name, rel = (t.name[:-1].rstrip(), "≤") if t.name.endswith("≤") else (t.name, "=")
            print(f"fit {name} {rel} {t.value:.4g} {t.unit}", file=stream)
    for line in filter_lines(run.filters):
        print(line, file=stream)


def filter_lines(rows: list[dict[str, Any]]) -> list[str]:
    """One line per noise-reduction filter (rows of ``RunReport.filters`` after ``raw``):
    noise density, each term before → after with the ratio's interval and its status
    (:func:`~benchctl.report.render.html.filters.term_text`, as in the html table), and its
    measured −3 dB bandwidth and delay at DC."""
    out = []
    for r in rows[1:]:
        nd, ratio = r["noise_density"], r["noise_density_ratio"]
        bits = [f"noise_density = {nd:.4g} µg/√Hz"
                + ("" if ratio is None else f" (×{ratio:.3g})")]
        st = r.get("settled_tau_s")
        bits.append("never settled: every term after it bounded only" if st is None else
                    f"terms fitted over τ ≥ {st:.4g} s (where it has settled; raw refitted there)")
        bits += [f"{name} [{t['unit']}] {term_text(t)}" for name, t in r["terms"].items()]
        resp = r.get("response") or {}
        if resp.get("bandwidth_3db_hz") is not None:
            bits.append(f"−3 dB {resp['bandwidth_3db_hz']:.3g} Hz")
        if resp.get("delay_s") is not None:
            bits.append(f"delay at DC {resp['delay_s']:.3g} s")
        out.append(f"filter {r['label']}: " + ", ".join(bits))
    return out
