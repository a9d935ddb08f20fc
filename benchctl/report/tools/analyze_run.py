"""``benchctl analyze RUN.h5``: one run file analysed exactly like a run of the report."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from benchctl.acquire.outdir import campaign_copy_for
from benchctl.acquire.runfile import read_run
from benchctl.report.compute import batch
from benchctl.report.compute.campaign_info import load_campaign_info
from benchctl.report.compute.options import apply_overrides
from benchctl.report.metrics import METRICS, stated_uncertainty
from benchctl.report.model import RunReport
from benchctl.report.render.html.filters import term_text
from benchctl.report.tables import fmt, plus_minus, uncertainty_text


def analyse_run_file(path: Path, sets: dict[str, Any] | None = None,
                     filters: Sequence[Any] = ()) -> RunReport:
    """Read (ConfigError on a foreign/corrupt file), validate its campaign's ``analysis:``
    settings (with the ``--set`` overrides ``sets`` and the ``--filter`` specs ``filters``
    appended), re-decode and analyse one run file."""
    run = read_run(path)
    info = load_campaign_info(campaign_copy_for(path), run.campaign_yaml, str(path))
    settings = apply_overrides(info.settings, sets or {}, filters)
    return batch.analyse_file(str(path), settings.model_dump(mode="json"))


def metric_line(run: RunReport, name: str) -> str | None:
    """``name = value unit`` with the metric's uncertainty in words (``97.2157 ± 0.0003 Hz
    (1σ)``, ``… (68.3 % interval a…b)``, ``… (bound a…b)``, ``name ≤ b unit (upper bound: …)``,
    ``(no uncertainty computed)`` for an estimate without one) and ``[notes k, …]`` for the
    run's notes that qualify it; None without a value or bound."""
    m = METRICS[name]
    v, u = run.metrics.get(name), run.uncertainty.get(name)
    unit = f" {m.unit}" if m.unit else ""
    if v is None and (u is None or u.upper_bound is None):
        return None
    if v is None:
        assert u is not None and u.upper_bound is not None
        text = f"{name} ≤ {fmt(u.upper_bound)}{unit} (upper bound: the data do not support it)"
    elif u is None:
        stated = stated_uncertainty(name)
        none = " (no uncertainty computed)" if stated == "none computed" else ""
        text = f"{name} = {fmt(v, integer=m.integer)}{unit}{none}"
    elif u.kind == "stderr" and u.stderr is not None:
        text = f"{name} = {plus_minus(float(v), u.stderr)}{unit} (1σ)"
    else:
        text = f"{name} = {fmt(v, integer=m.integer)}{unit} ({uncertainty_text(u)})"
    notes = [str(run.notes.index(t) + 1) for t in run.caveats.get(name, ()) if t in run.notes]
    if not notes:
        return text
    return f"{text} [note{'s' if len(notes) > 1 else ''} {', '.join(notes)}]"


def fit_line(run: RunReport) -> str | None:
    """``fit IEEE 952: χ²/dof = … on N τ points (a…b s): …`` — whether the power-law model
    describes the data (None without a fit)."""
    chi = run.metrics.get("fit_chi2_per_dof")
    if chi is None:
        return None
    c = run.curves.get("fit_ieee952")
    attrs = c.attrs if c is not None else {}
    span = ""
    if "tau_min_s" in attrs:
        pts = f"{attrs['n_points']} τ points, " if "n_points" in attrs else ""
        span = f" ({pts}τ {fmt(float(attrs['tau_min_s']))}…{fmt(float(attrs['tau_max_s']))} s)"
    verdict = ("the power-law model describes the data" if run.metrics.get("fit_model_adequate")
               else "the power-law model does NOT describe the data (see the notes)")
    return f"fit IEEE 952: χ²/dof = {float(chi):.3g}{span}: {verdict}"


def print_run(run: RunReport, stream: TextIO) -> None:
    """Metric lines of one run (each with its uncertainty), the fit's adequacy, peaks,
    filters and the run's notes (``note k: …``, the caveats of its numbers included)."""
    print(f"run {run.run_id} (index {run.index}) status={run.status}", file=stream)
    if run.error:
        print(f"error: {run.error}", file=stream)
    if run.raw_check:
        print(run.raw_check, file=stream)
    for name in METRICS:
        line = metric_line(run, name)
        if line is not None:
            print(line, file=stream)
    line = fit_line(run)
    if line is not None:
        print(line, file=stream)
    if run.peaks_hz:
        print("peaks [Hz]: " + ", ".join(f"{p:.5g}" for p in run.peaks_hz), file=stream)
    for line in filter_lines(run.filters):
        print(line, file=stream)
    for k, note in enumerate(run.notes, 1):
        print(f"note {k}: {note}", file=stream)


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
