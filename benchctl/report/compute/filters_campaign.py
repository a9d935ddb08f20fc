"""The campaign's before/after table of the noise-reduction filters, summarised across runs.

Computed from the per-run rows only (:func:`benchctl.report.compute.outcome.filter_rows`,
report.json ``runs[].filters``): per filter (its position ``i`` in ``analysis.filters`` and its
label) and per IEEE 952 term, the ratio after/before of the runs where the term is supported
both before and after (median, min, max, how many runs), and in how many runs the term is
supported before (raw) and after (filtered); the same summary for the noise-density ratio and
for the measured −3 dB bandwidth (Hz), noise bandwidth (Hz) and delay at DC (s). """

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from benchctl.report.model import RunReport

TERM_ORDER = ("N", "B", "K", "Q", "R")
RESPONSE_KEYS = ("bandwidth_3db_hz", "noise_bandwidth_hz", "delay_s")


def summary(values: Sequence[float | None]) -> dict[str, Any]:
    """``{median, min, max, n}`` of the finite values (None for each statistic when none)."""
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], dtype=float)
    if v.size == 0:
        return {"median": None, "min": None, "max": None, "n": 0}
    return {"median": float(np.median(v)), "min": float(v.min()), "max": float(v.max()),
            "n": int(v.size)}


def campaign_filter_table(runs: Sequence[RunReport]) -> list[dict[str, Any]]:
    """One entry per filter of the analysed runs, in ``analysis.filters`` order:
    ``position``, ``filter`` (label), ``runs`` (runs with this filter's row),
    ``noise_density_ratio`` and ``response`` (``{key: summary}``, keys
    :data:`RESPONSE_KEYS`) summaries, and ``terms``: ``{name: {unit, ratio: summary,
    supported_before, supported_after}}`` (counts of runs)."""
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
        terms = {}
        for n in names:
            unit = next(r["terms"][n]["unit"] for _, r in pairs if n in r["terms"])
            before = sum(bool(raw["terms"].get(n, {}).get("supported")) for raw, _ in pairs)
            after = sum(bool(r["terms"].get(n, {}).get("supported")) for _, r in pairs)
            terms[n] = {"unit": unit,
                        "ratio": summary([r["terms"].get(n, {}).get("ratio") for _, r in pairs]),
                        "supported_before": before, "supported_after": after}
        responses = [r.get("response") or {} for _, r in pairs]
        out.append({
            "position": i, "filter": label, "runs": len(pairs),
            "noise_density_ratio": summary([r.get("noise_density_ratio") for _, r in pairs]),
            "response": {k: summary([resp.get(k) for resp in responses]) for k in RESPONSE_KEYS},
            "terms": terms,
        })
    return out
