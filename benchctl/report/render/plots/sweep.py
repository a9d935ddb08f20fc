"""Campaign figures over a sweep: update rate vs configured ODR, comb spacing vs achieved USART
baud with the predicted-beat curve and the measured/predicted residual panel (its data from
:mod:`benchctl.report.compute.figures.comb_sweep`). Each measured point with its error bar
(1σ, or the bound of the paper's formula).
"""

from __future__ import annotations

import numpy as np
from matplotlib.ticker import NullFormatter

from benchctl.report.model import CombSweep, RunReport
from benchctl.report.render.plots.campaign import PAGE_WIDTH
from benchctl.report.render.plots.run import _figure, to_svg
from benchctl.report.tables import swept_parameters  # noqa: F401  (the page's name for it)

RATIO_TICKS = (0.1, 0.2, 0.25, 0.5, 1.0, 2.0, 4.0, 5.0, 10.0)


def _points(runs: list[RunReport], x_key: str, metrics: tuple[str, ...]
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x setting, y = the first of ``metrics`` a run has, (2, n) error bars) per run."""
    xs, ys, es = [], [], []
    for r in runs:
        name = next((m for m in metrics if r.metrics.get(m) is not None), None)
        if name is not None and x_key in r.settings:
            xs.append(float(r.settings[x_key]))
            ys.append(float(r.metrics[name]))  # type: ignore[arg-type]
            es.append(r.error_bar(name))
    return np.asarray(xs), np.asarray(ys), np.asarray(es, dtype=float).reshape(-1, 2).T


def rate_vs_odr_svg(runs: list[RunReport]) -> str | None:
    """Measured update rate (phase-connected fit, else the torn-event beat's; 1σ bars) and
    the paper's actual update rate (integer repeats; bars: its bound) vs configured ODR,
    with the nominal line and the runs' own predicted update rate (``predicted_update_rate``);
    nothing is computed here."""
    odr, rate, err = _points(runs, "odr_hz", ("update_rate", "update_rate_beat"))
    podr, paper, perr = _points(runs, "odr_hz", ("actual_update_rate",))
    if not odr.size and not podr.size:
        return None
    grid = np.unique(np.concatenate([odr, podr]))
    pred = sorted({(float(r.settings["odr_hz"]), float(r.metrics["predicted_update_rate"]))
                   for r in runs if "odr_hz" in r.settings
                   and r.metrics.get("predicted_update_rate")})  # type: ignore[arg-type]
    with _figure("rate-vs-odr", width=PAGE_WIDTH, height=3.4) as fig:
        ax = fig.add_subplot()
        one = {"marker": "_", "ms": 18, "mew": 1.2} if grid.size == 1 else {}  # a line of 1
        ax.plot(grid, grid, ":", color="0.5", label="nominal ODR", **one)
        if pred:
            ax.plot([p[0] for p in pred], [p[1] for p in pred], "--", color="C2",
                    label="predicted (the runs' bench profiles: predicted_update_rate)",
                    **({"marker": "_", "ms": 18, "mew": 1.2} if len(pred) == 1 else {}))
        if podr.size:
            ax.errorbar(podr, paper, yerr=perr, fmt="s", ms=3, mfc="none", color="C1",
                        capsize=2, label="the paper's actual update rate (integer repeats; "
                        "bars: its bound)")
        if odr.size:
            ax.errorbar(odr, rate, yerr=err, fmt="o", ms=3, color="C0", capsize=2,
                        label="measured update rate (±1σ)")
        if grid.size > 1 and grid.max() / grid.min() > 8:
            ax.set_xscale("log")
            ax.set_yscale("log")
        ax.set_xlabel("configured ODR [Hz]")
        ax.set_ylabel("effective update rate [Hz]")
        ax.set_title("effective update rate vs configured ODR")
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
        return to_svg(fig, fig.get_label(),
                      adjust={"left": 0.07, "right": 0.64, "bottom": 0.15, "top": 0.9})


def peaks_vs_baud_svg(data: CombSweep | None) -> str | None:
    """Two panels sharing the achieved-baud axis. Top (log y): each run's measured comb
    spacing (its PSD comb, else the torn-event beat; ±1σ) with the profile's predicted beat
    per setup and, where reads oversample and it differs, the predicted read-synchronous comb
    spacing (dotted). Bottom (log y): measured / predicted per run (±1σ), 1 drawn, ×2 and ×½
    marked, so a comb at a multiple of the prediction stands out (no run with a ratio: the top
    panel only). Data from
    :class:`benchctl.report.model.CombSweep`; nothing is computed here."""
    if data is None or not data.curves:
        return None
    with_ratio = any(p.ratio is not None for p in data.points)
    with _figure("peaks-vs-baud", width=PAGE_WIDTH, height=5.2 if with_ratio else 3.6) as fig:
        if with_ratio:
            top, res = fig.subplots(2, 1, sharex=True,
                                    gridspec_kw={"height_ratios": (2.2, 1.0)})
        else:  # no run has a comb: nothing to divide, no residual panel
            top, res = fig.add_subplot(), None
        for i, c in enumerate(data.curves):
            colour = f"C{i % 10}"
            top.plot(c.baud, c.beat_hz, "-", lw=0.8, color=colour,
                     label=f"predicted beat, {c.group}")
            if c.comb_spacing_hz is not None:
                top.plot(c.baud, c.comb_spacing_hz, ":", lw=0.9, color=colour,
                         label=f"predicted read-synchronous comb spacing, {c.group}")
            pts = [p for p in data.points if p.group == c.group]
            if pts:
                top.errorbar([p.baud for p in pts], [p.measured for p in pts],
                             yerr=np.asarray([p.measured_err for p in pts]).T, fmt="o", ms=4,
                             color=colour, capsize=2,
                             label=f"measured comb spacing / beat (±1σ), {c.group}")
            rp = [p for p in pts if p.ratio is not None]
            if rp and res is not None:
                res.errorbar([p.baud for p in rp], [p.ratio for p in rp],
                             yerr=[p.ratio_err or 0.0 for p in rp], fmt="o", ms=4, color=colour,
                             capsize=2, label=f"measured / predicted (±1σ), {c.group}")
        top.set_yscale("log")
        top.set_ylabel("comb spacing [Hz]")
        top.set_title("comb spacing vs achieved baud (sample PSD comb, else torn-event comb)")
        top.set_xlabel("achieved USART baud [bit/s]")
        top.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
        margins = {"left": 0.07, "right": 0.64, "bottom": 0.1 if with_ratio else 0.14,
                   "top": 0.93 if with_ratio else 0.9, "hspace": 0.45}
        if res is None:
            return to_svg(fig, fig.get_label(), adjust=margins)
        ratios = [p.ratio for p in data.points if p.ratio]
        lo = min([0.4, *(r / 1.3 for r in ratios)])
        hi = max([2.5, *(r * 1.3 for r in ratios)])
        res.axhline(1.0, color="0.3", lw=0.8, label="measured = predicted")
        for k, word in ((2.0, "×2"), (0.5, "×½")):
            res.axhline(k, color="0.5", lw=0.6, ls="--",
                        label="a comb at ×2 or ×½ the prediction" if k == 2.0 else None)
            res.text(1.005, k, word, transform=res.get_yaxis_transform(), fontsize=7,
                     va="center", color="0.4")
        res.set_yscale("log")
        res.set_ylim(lo, hi)
        res.set_yticks([t for t in RATIO_TICKS if lo <= t <= hi],
                       [f"{t:g}" for t in RATIO_TICKS if lo <= t <= hi])
        res.yaxis.set_minor_formatter(NullFormatter())
        res.set_ylabel("measured / predicted [1]")
        res.set_xlabel("achieved USART baud [bit/s]")
        res.set_title("residual: measured / predicted spacing per run (predicted: "
                      "expected_peak_spacing)", fontsize=8)
        top.tick_params(labelbottom=True)
        res.legend(loc="upper left", bbox_to_anchor=(1.03, 1.0), fontsize=7, frameon=False)
        return to_svg(fig, fig.get_label(), adjust=margins)
