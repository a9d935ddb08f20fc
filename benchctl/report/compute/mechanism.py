"""Which mechanism makes a campaign's comb: torn reads or read-synchronous interference.

Two mechanisms put structure at the beat into a bench's data (docs/simulator.md):

* **torn reads** — in ``pair`` read mode an update landing between the low- and high-byte reads
  mixes two updates; on an axis crossing the 0x00/0xFF byte boundary the sample jumps by
  ≈ ±256 LSB. The jumps cluster once per beat period, so the *torn-event* series has a comb,
  but their signs are random (up- and down-crossings are equally likely), so they put no lines
  into the *sample* PSD. ``burst`` reads (one multi-byte transaction) cannot tear.
* **read-synchronous interference** — the read cycle's bus activity disturbs the sensor, which
  samples it at its own update instants: harmonics of the read rate alias to multiples of the
  beat, a comb in the *sample* PSD that persists in ``burst`` mode and on axes off the byte
  boundary.

A sample-PSD comb counts only when it is at the read-synchronous spacing or follows from it
(metric ``peak_spacing_read_sync``, :mod:`benchctl.analysis.comb.expect`); a comb unrelated to
the read rate (a signal's harmonics) is listed but is evidence for neither mechanism.
The verdict compares runs by read mode: a sample-PSD comb (metric ``peak_spacing``) in
``burst`` runs → interference; torn reads in ``pair`` runs that vanish in ``burst`` runs, with
no sample-PSD comb in ``burst`` → torn reads. Without ``burst`` runs the two cannot be told
apart and the verdict says so. Thresholds: a mode *has a comb* when at least half of its
analysed runs report one; it *has torn reads* when its median torn-read rate is ≥
``TORN_RATE_MIN`` per frame.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from benchctl.report.model import MechanismVerdict, ModeEvidence, RunReport

#: torn reads per frame at or above which a read mode "has torn reads"
TORN_RATE_MIN = 1e-4

VERDICTS = ("interference", "torn reads", "no comb", "undetermined")


def _read_sync_comb(r: RunReport) -> bool:
    """A sample-PSD comb that is at (or follows from) the read-synchronous spacing; a comb
    unrelated to it (e.g. a signal's harmonics) is no evidence for either mechanism."""
    return r.metrics.get("peak_spacing") is not None and r.metrics.get(
        "peak_spacing_read_sync") != 0


def _evidence(mode: str, runs: Sequence[RunReport]) -> ModeEvidence:
    combs = sum(1 for r in runs if _read_sync_comb(r))
    other = sum(1 for r in runs if r.metrics.get("peak_spacing") is not None) - combs
    rates = [r.metrics["torn_reads"] / r.metrics["frames"] for r in runs
             if r.metrics.get("torn_reads") is not None and r.metrics.get("frames")]
    return ModeEvidence(mode, len(runs), combs, float(np.median(rates)) if rates else None,
                        other)


def _has_comb(e: ModeEvidence | None) -> bool:
    return e is not None and e.runs > 0 and 2 * e.with_sample_comb >= e.runs


def _has_torn(e: ModeEvidence | None) -> bool:
    return e is not None and (e.median_torn_per_frame or 0.0) >= TORN_RATE_MIN


def mechanism_verdict(runs: Sequence[RunReport]) -> MechanismVerdict:
    """The verdict over a campaign's analysed bench runs (see the module docstring)."""
    by_mode: dict[str, list[RunReport]] = {}
    for r in runs:
        if r.ok and "read_mode" in r.settings:
            by_mode.setdefault(str(r.settings["read_mode"]), []).append(r)
    modes = [_evidence(m, rs) for m, rs in sorted(by_mode.items())]
    pair = next((e for e in modes if e.read_mode == "pair"), None)
    burst = next((e for e in modes if e.read_mode == "burst"), None)
    reasons: list[str] = []
    for e in modes:
        torn = "n/a" if e.median_torn_per_frame is None else f"{e.median_torn_per_frame:.2g}"
        other = (f" (+{e.with_other_comb} not at the read-synchronous spacing, not counted)"
                 if e.with_other_comb else "")
        reasons.append(f"{e.read_mode}: sample-PSD comb in {e.with_sample_comb}/{e.runs} runs"
                       f"{other}, torn reads {torn}/frame")
    if not modes:
        return MechanismVerdict("undetermined", modes, ["no analysed bench runs"])
    if burst is None:
        if _has_comb(pair) or _has_torn(pair):
            reasons.append("no burst-mode runs: interference and torn reads cannot be told "
                           "apart (add read_mode: [pair, burst])")
            return MechanismVerdict("undetermined", modes, reasons)
        return MechanismVerdict("no comb", modes, reasons)
    if _has_comb(burst):
        reasons.append("the sample-PSD comb persists with burst reads, which cannot tear")
        if _has_torn(pair):
            reasons.append("pair reads also tear, but torn reads put no lines into the sample "
                           "PSD")
        return MechanismVerdict("interference", modes, reasons)
    if _has_torn(pair) and not _has_torn(burst):
        reasons.append("torn reads in pair mode vanish with burst reads, and no sample-PSD "
                       "comb remains")
        return MechanismVerdict("torn reads", modes, reasons)
    if _has_comb(pair):
        reasons.append("a sample-PSD comb in pair mode only, without torn reads: unexplained")
        return MechanismVerdict("undetermined", modes, reasons)
    return MechanismVerdict("no comb", modes, reasons)
