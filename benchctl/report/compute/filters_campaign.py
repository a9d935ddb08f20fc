"""The campaign's before/after table of the noise-reduction filters, summarised across runs.

Computed from the per-run rows only (:func:`benchctl.report.compute.outcome.filter_rows`,
report.json ``runs[].filters``): per filter (its position ``i`` in ``analysis.filters`` and its
label) and per IEEE 952 term, how many runs call it changed / unchanged / removed (bound) /
not resolved (docs/analysis/filters.md, *Terms after a filter*) and the campaign's
``verdict`` (the runs' common status, else ``mixed``), the ratio after/before of the runs
where both sides have a value (median, min, max, how many runs) and the hull of the runs'
ratio intervals (every decided run's interval lies inside it), and in how many runs the term
is supported before and after; the same summary for the noise-density ratio, for the measured
−3 dB bandwidth (Hz), noise bandwidth (Hz) and delay at DC (s), and for the τ (s) the filtered
records are fitted from. """

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from benchctl.report.model import RunReport

TERM_ORDER = ("N", "B", "K", "Q", "R")
RESPONSE_KEYS = ("bandwidth_3db_hz", "noise_bandwidth_hz", "delay_s")
#: per-run statuses of a term after a filter (benchctl.analysis.filters.change.STATUSES)
STATUSES = ("changed", "unchanged", "removed (bound)", "not resolved")
#: statuses whose ratio interval says something (the hull is taken over these runs)
DECIDED = ("changed", "unchanged", "removed (bound)")


def summary(values: Sequence[float | None]) -> dict[str, Any]:
    """``{median, min, max, n}`` of the finite values (None for each statistic when none)."""
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], dtype=float)
    if v.size == 0:
        return {"median": None, "min": None, "max": None, "n": 0}
    return {"median": float(np.median(v)), "min": float(v.min()), "max": float(v.max()),
            "n": int(v.size)}


def interval_hull(terms: Sequence[dict[str, Any]]) -> dict[str, float | None]:
    """``{low, high}``: the smallest interval holding the ratio interval of every term row
    whose status is decided (:data:`DECIDED`); ``high`` None when one of them is unbounded
    above, both None without such rows."""
    rows = [t for t in terms if t.get("status") in DECIDED]
    if not rows:
        return {"low": None, "high": None}
    lows = [t.get("ratio_low") for t in rows]
    highs = [t.get("ratio_high") for t in rows]
    return {"low": None if any(v is None for v in lows) else float(min(lows)),
            "high": None if any(v is None for v in highs) else float(max(highs))}


def _term_entry(n: str, pairs: list[tuple[dict[str, Any], dict[str, Any]]]) -> dict[str, Any]:
    rows = [r["terms"][n] for _, r in pairs if n in r["terms"]]
    counts = {s: sum(t.get("status") == s for t in rows) for s in STATUSES}
    seen = {t.get("status") for t in rows}
    verdict = next(iter(seen)) if len(seen) == 1 else ("mixed" if seen else None)
    return {
        "unit": rows[0]["unit"], "verdict": verdict, "status": counts,
        "ratio": summary([t.get("ratio") for t in rows]),
        "ratio_interval": interval_hull(rows),
        "supported_before": sum(bool(raw["terms"].get(n, {}).get("supported"))
                                for raw, _ in pairs),
        "supported_after": sum(bool(t.get("supported")) for t in rows),
    }


def campaign_filter_table(runs: Sequence[RunReport]) -> list[dict[str, Any]]:
    """One entry per filter of the analysed runs, in ``analysis.filters`` order:
    ``position``, ``filter`` (label), ``runs`` (runs with this filter's row),
    ``noise_density_ratio``, ``settled_tau_s`` and ``response`` (``{key: summary}``, keys
    :data:`RESPONSE_KEYS`) summaries, and ``terms``: ``{name: {unit, verdict, status:
    {status: runs}, ratio: summary, ratio_interval: {low, high}, supported_before,
    supported_after}}`` (counts of runs; ``supported_before`` in the raw record's own
    fit)."""
    groups: dict[tuple[int, str], list[tuple[dict[str, Any], dict[str, Any]]]] = {}
    for run in runs:
        if not run.filters:
            continue
        raw, rows = run.filters[0], run.filters[1:]
        for i, row in enumerate(rows):
            groups.setdefault((i, str(row["label"])), []).append((raw, row))
    out = []
    for (i, label), pairs in sorted(groups.items()):
        names = [n for n in TERM_ORDER if any(n in r["terms"] for _, r in pairs)]
        responses = [r.get("response") or {} for _, r in pairs]
        out.append({
            "position": i, "filter": label, "runs": len(pairs),
            "noise_density_ratio": summary([r.get("noise_density_ratio") for _, r in pairs]),
            "settled_tau_s": summary([r.get("settled_tau_s") for _, r in pairs]),
            "response": {k: summary([resp.get(k) for resp in responses]) for k in RESPONSE_KEYS},
            "terms": {n: _term_entry(n, pairs) for n in names},
        })
    return out
