"""Notes that every run of a campaign has belong to the campaign, once (pure).

A run note says something about that run. When every analysed run of a report (two or more)
carries the same note — the same sentence up to its numbers, e.g. "host-clock payload rate
X bit/s disagrees with the MCU counters (Y bit/s)" on a bench whose host clock never follows
the stream — it is a property of the bench or the campaign, and repeated per run it buries the
notes that differ. Such a note is taken out of the runs and stated once in the campaign's
notes, its numbers as they were when equal and as their range ``low…high`` when not. Notes
that qualify a number of the run (``RunReport.caveats``, e.g. "the model does not describe
the data" for the fit terms) always stay with the run.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

from benchctl.report.model import RunReport

#: a decimal number as notes print them (sign, decimals, exponent)
NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def template(text: str) -> str:
    """The note with every number replaced by ``#`` (notes equal up to their numbers share
    it)."""
    return NUMBER.sub("#", text)


def _merge(texts: Sequence[str]) -> str:
    """One sentence for notes of one template: each number as it was where all agree, else
    ``low…high`` of the values seen."""
    pieces = NUMBER.split(texts[0])
    numbers = [NUMBER.findall(t) for t in texts]
    out = [pieces[0]]
    for i, rest in enumerate(pieces[1:]):
        seen = [n[i] for n in numbers]
        if len(set(seen)) == 1:
            out.append(seen[0])
        else:
            lo = min(seen, key=float)
            hi = max(seen, key=float)
            out.append(f"{lo}…{hi}")
        out.append(rest)
    return "".join(out)


def hoist_common_notes(runs: Sequence[RunReport]) -> list[str]:
    """Move the notes every analysed run has (two or more runs; by :func:`template`; caveats
    excepted) out of the runs; returns them as campaign notes, in the first run's order:
    ``every analysed run (N of N): <note>``."""
    good = [r for r in runs if r.ok]
    if len(good) < 2:
        return []

    def movable(run: RunReport) -> dict[str, list[str]]:
        fixed = {t for texts in run.caveats.values() for t in texts}
        by: dict[str, list[str]] = {}
        for n in run.notes:
            if n not in fixed:
                by.setdefault(template(n), []).append(n)
        return by

    per_run = [movable(r) for r in good]
    common = [t for t in per_run[0] if all(t in m for m in per_run[1:])]
    if not common:
        return []
    out = []
    for t in common:
        texts = [n for m in per_run for n in m[t]]
        out.append(f"every analysed run ({len(good)} of {len(good)}): {_merge(texts)}")
    for run, by in zip(good, per_run, strict=True):
        gone = {n for t in common for n in by[t]}
        run.notes = [n for n in run.notes if n not in gone]
    return out
