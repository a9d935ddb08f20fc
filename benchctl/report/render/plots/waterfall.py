"""The campaign waterfall: every run's ASD as one row of colour (dB re 1 µg/√Hz) against
frequency (x, linear) and the swept setting (y, one row per run in its order), with each run's
predicted comb teeth as markers at the top of its row.

Data from :class:`benchctl.report.model.Waterfall` (computed, ASDs reduced by mean power, in
:mod:`benchctl.report.compute.figures.waterfall`); nothing is computed here but the dB scale.
"""

from __future__ import annotations

import numpy as np

from benchctl.report.model import Waterfall
from benchctl.report.render.plots.campaign import PAGE_WIDTH, param_label
from benchctl.report.render.plots.run import _figure, to_svg

CMAP = "viridis"
TOOTH_WORDS = {"expected_peak_spacing": "expected read-synchronous spacing "
                                        "(expected_peak_spacing)",
               "predicted_beat": "predicted beat (predicted_beat)"}


def _row_label(value: object, index: int, duplicate: bool) -> str:
    text = f"{value:g}" if isinstance(value, int | float) and not isinstance(value, bool) \
        else str(value)
    return f"{text} (#{index})" if duplicate else text


def waterfall_svg(data: Waterfall | None) -> str | None:
    """The figure (module docstring), None without data."""
    if data is None or not data.rows:
        return None
    n = len(data.rows)
    with np.errstate(divide="ignore", invalid="ignore"):
        db = 20.0 * np.log10(np.vstack([r.asd_ug_rthz for r in data.rows]))
    db[~np.isfinite(db)] = np.nan
    edges = data.f_edges_hz
    height = max(3.4, 1.6 + 0.26 * n)
    with _figure("waterfall", width=PAGE_WIDTH, height=height) as fig:
        ax = fig.add_subplot()
        im = ax.imshow(db, aspect="auto", origin="lower", interpolation="nearest", cmap=CMAP,
                       extent=(float(edges[0]), float(edges[-1]), -0.5, n - 0.5),
                       vmin=float(np.nanpercentile(db, 1)), vmax=float(np.nanmax(db)))
        seen: set[str] = set()
        for i, r in enumerate(data.rows):
            if not r.teeth_hz.size:
                continue
            label = f"predicted comb teeth: k × {TOOTH_WORDS.get(r.spacing_metric or '', '')}"
            ax.plot(r.teeth_hz, np.full(r.teeth_hz.size, i + 0.36), "v", ms=3.2, mfc="white",
                    mec="black", mew=0.3, ls="none", label=None if label in seen else label)
            seen.add(label)
        values = [r.value for r in data.rows]
        dup = len(set(map(str, values))) < n
        ax.set_yticks(range(n), [_row_label(r.value, r.run_index, dup)
                                 for r in data.rows])
        ax.set_ylim(-0.5, n - 0.5)
        ax.grid(False)
        ax.set_xlabel("frequency [Hz] (linear)")
        ax.set_ylabel((param_label(data.param) if data.param else "run index [1]")
                      + ", one row per run")
        ax.set_title(f"ASD of {n} runs against {data.param or 'run index'} and frequency "
                     "(mean-power bins)")
        bottom = (0.55 + (0.3 if seen else 0.0)) / height  # x label, then the legend below
        top = 1 - 0.35 / height
        cax = fig.add_axes((0.905, bottom, 0.014, top - bottom))
        bar = fig.colorbar(im, cax=cax)
        bar.set_label("ASD [dB re 1 µg/√Hz]")
        if seen:
            fig.legend(loc="lower left", bbox_to_anchor=(0.06, 0.0), fontsize=7, frameon=False,
                       ncol=2)
        return to_svg(fig, fig.get_label(),
                      adjust={"left": 0.07, "right": 0.89, "bottom": bottom, "top": top})
