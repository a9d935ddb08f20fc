"""The campaign waterfall's data: every run's ASD on one frequency grid, a row per run.

Rows are sorted by the swept setting (``usart_baud`` when it is swept, else the first swept
setting: :func:`benchctl.report.tables.sweep_param`, then the run index). Each run's
ASD (its full-resolution ``psd`` curve, else the report's reduced ASD) is reduced by **mean
power** onto :data:`BINS` linear bins from 0 Hz to the lowest Nyquist frequency of the runs
(:func:`benchctl.report.reduce.mean_power_on_edges`), so a bin's level is the ASD's and a line
keeps its power share.

The predicted comb teeth of a run are the multiples of its expected read-synchronous spacing
``expected_peak_spacing`` (else its ``predicted_beat``) below the top frequency; they are left
out (with a note) where the spacing is below :data:`MIN_TOOTH_BINS` bins, where the grid cannot
show separate teeth. Nothing is made for fewer than :data:`MIN_RUNS` runs with an ASD.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from benchctl.report.model import RunReport, Waterfall, WaterfallRow
from benchctl.report.reduce import mean_power_on_edges
from benchctl.report.tables import sweep_param

MIN_RUNS = 3
BINS = 1200
MIN_TOOTH_BINS = 3.0
#: the metrics a run's predicted tooth spacing comes from, first found
SPACING_METRICS = ("expected_peak_spacing", "predicted_beat")


def _asd(run: RunReport) -> tuple[np.ndarray, np.ndarray] | None:
    c = run.curves.get("psd")
    if c is not None and "f_hz" in c.columns and "asd_ug_rthz" in c.columns:
        f, a = np.asarray(c.columns["f_hz"], float), np.asarray(c.columns["asd_ug_rthz"], float)
    elif run.psd is not None:
        f, a = np.asarray(run.psd.x, float), np.asarray(run.psd.y, float)
    else:
        return None
    return (f, a) if f.size >= 2 else None


def _key(run: RunReport, param: str | None) -> tuple[int, float, str, int]:
    v = run.settings.get(param) if param else None
    if isinstance(v, int | float) and not isinstance(v, bool):
        return (0, float(v), "", run.index)
    return (1, 0.0, str(v), run.index)


def waterfall(runs: Sequence[RunReport]) -> Waterfall | None:
    """The figure data of the analysed ``runs`` (module docstring), None for fewer than
    :data:`MIN_RUNS` with an ASD."""
    spectra = {r.index: s for r in runs if r.ok and (s := _asd(r)) is not None}
    good = [r for r in runs if r.index in spectra]
    if len(good) < MIN_RUNS:
        return None
    param = sweep_param(good)
    good.sort(key=lambda r: _key(r, param))
    top = min(float(np.max(f)) for f, _ in spectra.values())
    edges = np.linspace(0.0, top, BINS + 1)
    width = top / BINS
    rows, skipped = [], []
    for r in good:
        f, a = spectra[r.index]
        spacing, metric = None, None
        for m in SPACING_METRICS:
            v = r.metrics.get(m)
            if v is not None and np.isfinite(float(v)) and float(v) > 0:
                spacing, metric = float(v), m
                break
        teeth = np.empty(0)
        if spacing is not None:
            if spacing >= MIN_TOOTH_BINS * width:
                teeth = np.arange(1, int(top / spacing) + 1) * spacing
            else:
                skipped.append(r.index)
        rows.append(WaterfallRow(r.index, r.settings.get(param) if param else r.index,
                                 mean_power_on_edges(f, a, edges), spacing, metric, teeth))
    notes = [f"ASD of {len(rows)} runs reduced by mean power to {BINS} bins of "
             f"{width:.3g} Hz (0 … {top:.5g} Hz, the lowest Nyquist frequency of the runs)"]
    if skipped:
        notes.append(f"runs {', '.join(map(str, skipped))}: predicted teeth not drawn (spacing "
                     f"below {MIN_TOOTH_BINS:g} bins of {width:.3g} Hz)")
    return Waterfall(param, edges, rows, notes)
