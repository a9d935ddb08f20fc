"""``benchctl compare A B``: the metrics of two sets of runs side by side (pure table logic).

Runs are paired by run id, then (for the runs left over) by equal settings, in run order. For
every metric both runs of a pair have a number for: value A and B, each with its 1σ-equivalent
standard error where the report has one (:meth:`benchctl.report.model.Uncertainty.sigma`),
difference B − A (the metric's unit), % difference 100 · (B − A) / |A| (None when A is 0) and
the difference in standard errors |B − A| / √(σ_A² + σ_B²) (runs independent).

A tolerance (``--tolerance METRIC=PCT`` or ``METRIC=Kσ`` / ``METRIC=Ksigma``, both kinds may be
given for one metric) allows |% difference| ≤ PCT (A being 0: equal values) and/or |B − A| ≤
K · √(σ_A² + σ_B²); with both the larger allowance applies (as in ``expect:``). A σ tolerance
that has no standard error for both runs, and no % tolerance to fall back on, cannot judge the
pair: ``UNJUDGED``, which fails like a breach.
"""

from __future__ import annotations

import html as html_mod
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from benchctl.errors import ConfigError
from benchctl.report.metrics import METRICS, renamed_hint
from benchctl.report.model import RunReport
from benchctl.report.tables import fmt, plus_minus


@dataclass(frozen=True)
class Tolerance:
    """Allowed difference of one metric: ``pct`` % of |A| and/or ``sigmas`` combined 1σ."""

    pct: float | None = None
    sigmas: float | None = None

    def text(self) -> str:
        """``5 %``, ``2σ``, ``5 % or 2σ``."""
        bits = ([] if self.pct is None else [f"{self.pct:g} %"]) + (
            [] if self.sigmas is None else [f"{self.sigmas:g}σ"])
        return " or ".join(bits)


@dataclass
class MetricDiff:
    """One metric of one pair (units: the metric's; ``pct`` in %; ``a_sigma``/``b_sigma``
    1σ-equivalent standard errors, None: none; ``z`` = |diff| / √(σ_A² + σ_B²));
    ``verdict`` ``ok``, ``BREACH``, ``UNJUDGED`` or None (no tolerance)."""

    metric: str
    unit: str
    a: float
    b: float
    diff: float
    pct: float | None
    a_sigma: float | None = None
    b_sigma: float | None = None
    z: float | None = None
    tolerance_pct: float | None = None
    tolerance_sigma: float | None = None
    verdict: str | None = None

    @property
    def breached(self) -> bool:
        """True when the tolerance is exceeded or cannot judge the pair (``UNJUDGED``)."""
        return self.verdict in ("BREACH", "UNJUDGED")


@dataclass
class Pair:
    """Two runs compared, how they were matched, and their metric rows."""

    a: RunReport
    b: RunReport
    matched_by: str  # "run id" | "settings"
    rows: list[MetricDiff] = field(default_factory=list)


@dataclass
class Comparison:
    """All pairs plus the runs of A and B that found no partner."""

    pairs: list[Pair]
    only_a: list[RunReport]
    only_b: list[RunReport]

    @property
    def breaches(self) -> list[tuple[Pair, MetricDiff]]:
        return [(p, r) for p in self.pairs for r in p.rows if r.breached]


_SIGMA = re.compile(r"^([0-9.eE+-]+)\s*(σ|sigma)$")


def parse_tolerances(items: Sequence[str]) -> dict[str, Tolerance]:
    """``["noise_density=5", "noise_density=2sigma", …]`` -> {metric: Tolerance}; ConfigError
    (exit 2) naming what is wrong."""
    out: dict[str, Tolerance] = {}
    for item in items:
        name, sep, raw = item.partition("=")
        name = name.strip()
        if not sep or name not in METRICS:
            raise ConfigError(f"--tolerance {item}: unknown metric {name!r}{renamed_hint(name)} "
                              f"(allowed: METRIC=PCT or METRIC=Kσ with METRIC one of "
                              f"{', '.join(METRICS)})")
        text = raw.strip()
        m = _SIGMA.match(text)
        try:
            number = float(m.group(1) if m else text.rstrip("%").strip())
        except ValueError:
            number = float("nan")
        if not (math.isfinite(number) and number >= 0):
            raise ConfigError(f"--tolerance {item}: {raw!r} is not allowed (allowed: a "
                              "percentage ≥ 0, e.g. 5 or 5%, or a number of standard errors "
                              "≥ 0, e.g. 2sigma or 2σ)")
        old = out.get(name, Tolerance())
        out[name] = replace(old, sigmas=number) if m else replace(old, pct=number)
    return out


def _settings_key(run: RunReport) -> tuple[tuple[str, str], ...]:
    return tuple(sorted((k, repr(v)) for k, v in run.settings.items()))


def pair_runs(a: Sequence[RunReport], b: Sequence[RunReport]) -> tuple[
        list[tuple[RunReport, RunReport, str]], list[RunReport], list[RunReport]]:
    """Pairs by run id, then by equal settings; plus the unpaired runs of A and of B."""
    pairs: list[tuple[RunReport, RunReport, str]] = []
    left_b = list(b)
    rest_a = []
    for ra in a:
        hit = next((rb for rb in left_b if rb.run_id == ra.run_id), None)
        if hit is None:
            rest_a.append(ra)
        else:
            left_b.remove(hit)
            pairs.append((ra, hit, "run id"))
    only_a = []
    for ra in rest_a:
        hit = next((rb for rb in left_b if ra.settings and
                    _settings_key(rb) == _settings_key(ra)), None)
        if hit is None:
            only_a.append(ra)
        else:
            left_b.remove(hit)
            pairs.append((ra, hit, "settings"))
    return pairs, only_a, left_b


def _number(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, int | float):
        return None
    return float(v) if math.isfinite(v) else None


def _sigma(run: RunReport, name: str) -> float | None:
    u = run.uncertainty.get(name)
    return None if u is None else u.sigma()


def _verdict(r: MetricDiff, tol: Tolerance) -> str:
    """ok / BREACH / UNJUDGED of one row under ``tol`` (the larger allowance applies)."""
    within: list[bool] = []
    if tol.pct is not None:
        within.append(abs(r.pct) <= tol.pct if r.pct is not None else r.diff == 0)
    if tol.sigmas is not None and r.z is not None:
        within.append(r.z <= tol.sigmas)
    elif tol.sigmas is not None and r.diff == 0:
        within.append(True)
    if not within:
        return "UNJUDGED"
    return "ok" if any(within) else "BREACH"


def metric_rows(a: RunReport, b: RunReport,
                tolerances: dict[str, Tolerance]) -> list[MetricDiff]:
    """The metric rows of one pair, in registry order."""
    rows = []
    for name, m in METRICS.items():
        va, vb = _number(a.metrics.get(name)), _number(b.metrics.get(name))
        if va is None or vb is None:
            continue
        diff = vb - va
        pct = None if va == 0 else 100.0 * diff / abs(va)
        sa, sb = _sigma(a, name), _sigma(b, name)
        se = math.hypot(sa, sb) if sa is not None and sb is not None else None
        z = abs(diff) / se if se else None
        r = MetricDiff(name, m.unit, va, vb, diff, pct, sa, sb, z)
        tol = tolerances.get(name)
        if tol is not None:
            r.tolerance_pct, r.tolerance_sigma = tol.pct, tol.sigmas
            r.verdict = _verdict(r, tol)
        rows.append(r)
    return rows


def compare_runs(a: Sequence[RunReport], b: Sequence[RunReport],
                 tolerances: dict[str, Tolerance] | None = None) -> Comparison:
    """Pair the runs and compute every pair's metric rows."""
    tol = tolerances or {}
    pairs, only_a, only_b = pair_runs(a, b)
    out = [Pair(ra, rb, how, metric_rows(ra, rb, tol)) for ra, rb, how in pairs]
    return Comparison(out, only_a, only_b)


def missing_tolerance_metrics(cmp: Comparison, tolerances: dict[str, Tolerance]) -> list[str]:
    """Tolerance metrics no pair has a value for in both runs (they judge nothing)."""
    have = {r.metric for p in cmp.pairs for r in p.rows}
    return [m for m in tolerances if m not in have]


def _pct(p: float | None) -> str:
    return "n/a" if p is None else f"{p:+.3g} %"


def _value(v: float, sigma: float | None) -> str:
    return fmt(v) if sigma is None else plus_minus(v, sigma)


def _z(z: float | None) -> str:
    return "" if z is None else f"  ({z:.2g}σ)"


def _verdict_text(r: MetricDiff) -> str:
    if r.verdict is None:
        return ""
    tol = Tolerance(r.tolerance_pct, r.tolerance_sigma).text()
    why = ": no standard error for both runs" if r.verdict == "UNJUDGED" else ""
    return f"  {r.verdict} (tolerance {tol}{why})"


def text_lines(cmp: Comparison) -> list[str]:
    """The table as text: a heading per pair, one row per metric (values ± 1σ where known,
    the difference in standard errors)."""
    lines: list[str] = []
    for p in cmp.pairs:
        lines.append(f"pair A #{p.a.index} {p.a.run_id} | B #{p.b.index} {p.b.run_id} "
                     f"(matched by {p.matched_by})")
        w = max((len(r.metric) for r in p.rows), default=6)
        for r in p.rows:
            unit = f" {r.unit}" if r.unit else ""
            lines.append(f"  {r.metric:<{w}}  A {_value(r.a, r.a_sigma)}  B "
                         f"{_value(r.b, r.b_sigma)}  diff {fmt(r.diff)}{unit}  {_pct(r.pct)}"
                         f"{_z(r.z)}{_verdict_text(r)}")
        if not p.rows:
            lines.append("  no metric computed in both runs")
    for side, runs in (("A", cmp.only_a), ("B", cmp.only_b)):
        for r in runs:
            lines.append(f"only in {side}: #{r.index} {r.run_id} (no run with that id or "
                         "those settings)")
    return lines


def comparison_json(cmp: Comparison) -> dict[str, Any]:
    """Machine-readable comparison (pairs with rows, unpaired runs, breaches)."""
    def ident(r: RunReport) -> dict[str, Any]:
        return {"index": r.index, "run_id": r.run_id, "file": r.path}

    return {
        "pairs": [{"a": ident(p.a), "b": ident(p.b), "matched_by": p.matched_by,
                   "metrics": [{**vars(r), "breached": r.breached} for r in p.rows]}
                  for p in cmp.pairs],
        "only_a": [ident(r) for r in cmp.only_a],
        "only_b": [ident(r) for r in cmp.only_b],
        "breaches": len(cmp.breaches),
    }


MAX_HTML_PAIRS = 40
BAD = ' class="bad"'


def render_html(cmp: Comparison, label_a: str, label_b: str) -> str:
    """One self-contained page: per pair the metric table and the ADEV and ASD of A and B
    overlaid (:mod:`benchctl.report.render.plots.campaign`)."""
    from benchctl.report.render.plots.campaign import overlay_adev_svg, overlay_asd_svg

    e = html_mod.escape
    parts = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
             "<title>benchctl compare</title><style>body{font-family:sans-serif;margin:1em}"
             "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 6px;"
             "text-align:right}.bad{color:#b00;font-weight:bold}svg{max-width:100%;"
             "height:auto}</style></head><body>",
             f"<h1>benchctl compare</h1><p>A: {e(label_a)}<br>B: {e(label_b)}<br>"
             f"{len(cmp.pairs)} pairs, {len(cmp.breaches)} tolerance breaches</p>"]
    for p in cmp.pairs[:MAX_HTML_PAIRS]:
        parts.append(f"<h2>A #{p.a.index} {e(p.a.run_id)} | B #{p.b.index} {e(p.b.run_id)} "
                     f"(matched by {e(p.matched_by)})</h2>")
        rows = "".join(
            f"<tr{BAD if r.breached else ''}><td>{e(r.metric)}</td>"
            f"<td>{e(r.unit)}</td><td>{e(_value(r.a, r.a_sigma))}</td>"
            f"<td>{e(_value(r.b, r.b_sigma))}</td><td>{e(fmt(r.diff))}</td>"
            f"<td>{e(_pct(r.pct))}</td><td>{'' if r.z is None else f'{r.z:.2g}'}</td>"
            f"<td>{e(_verdict_text(r).strip())}</td></tr>"
            for r in p.rows)
        parts.append("<table><tr><th>metric</th><th>unit</th><th>A (± 1σ)</th><th>B (± 1σ)</th>"
                     "<th>B − A</th><th>%</th><th>|B − A| / σ</th><th>tolerance</th></tr>"
                     f"{rows}</table>")
        two = [replace(p.a, run_id=f"A {p.a.run_id}"), replace(p.b, run_id=f"B {p.b.run_id}")]
        for svg in (overlay_adev_svg(two, ()), overlay_asd_svg(two, ())):
            if svg:
                parts.append(f"<div>{svg}</div>")
    if len(cmp.pairs) > MAX_HTML_PAIRS:
        parts.append(f"<p>{len(cmp.pairs) - MAX_HTML_PAIRS} more pairs: see the text output</p>")
    parts.append("</body></html>")
    return "\n".join(parts)
