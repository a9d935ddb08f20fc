"""The mismatch campaign figure: k′/k against f_r/f_u (log x) for the band density, N and K.

One panel per quantity: each run's as-sampled value over the configured truth (open circles)
and its referred-to-sensor value (filled squares), with their 1σ intervals as error bars; the
mismatch law's expected as-sampled k′/k per ODR (lines, drawn only over the ratios that ODR's
runs span) and k′/k = 1 (the sensor). Data from :class:`benchctl.report.model.MismatchCampaign`
(computed in :mod:`benchctl.report.compute.mismatch.campaign`); nothing is computed here.
"""

from __future__ import annotations

from matplotlib.ticker import NullFormatter

from benchctl.report.model import MismatchCampaign, MismatchPoint
from benchctl.report.render.plots.campaign import PAGE_WIDTH
from benchctl.report.render.plots.run import _figure, to_svg

TICKS = (0.1, 0.2, 0.3, 0.5, 1.0, 2.0, 3.0, 5.0, 10.0, 20.0, 30.0)
TITLES = {"noise_density": "band noise density",
          "velocity_random_walk": "N (velocity random walk)",
          "acceleration_random_walk": "K (acceleration random walk)"}


def _bars(values: list[tuple[float, float | None, float | None]]) -> list[list[float]]:
    """(2, n) error bars of (value, low, high) triples (0 where an end is missing)."""
    return [[v - lo if lo is not None else 0.0 for v, lo, _ in values],
            [hi - v if hi is not None else 0.0 for v, _, hi in values]]


def _series(points: list[MismatchPoint], which: str
            ) -> tuple[list[float], list[tuple[float, float | None, float | None]]]:
    xs, vs = [], []
    for p in points:
        v = p.as_sampled if which == "as_sampled" else p.referred
        if v is not None:
            xs.append(p.ratio)
            vs.append(v)
    return xs, vs


def mismatch_svg(data: MismatchCampaign | None) -> str | None:
    """The figure (module docstring), None without data."""
    if data is None or not data.points:
        return None
    quantities = [q for q in data.quantities
                  if any(p.quantity == q and p.as_sampled for p in data.points)]
    if not quantities:
        return None
    with _figure("mismatch", width=PAGE_WIDTH, height=2.4 * len(quantities)) as fig:
        axes = fig.subplots(len(quantities), 1, sharex=True, squeeze=False)[:, 0]
        for ax, q in zip(axes, quantities, strict=True):
            pts = [p for p in data.points if p.quantity == q]
            for i, c in enumerate(data.curves):
                ax.plot(c.ratio, c.k_ratio[q], "-", lw=1.0, color=f"C{2 + i}", label=c.label)
            ax.axhline(1.0, ls=":", color="0.4", lw=0.8, label="sensor (k′/k = 1)")
            xs, vs = _series(pts, "as_sampled")
            if xs:
                ax.errorbar(xs, [v for v, _, _ in vs], yerr=_bars(vs), fmt="o", ms=4, mfc="none",
                            color="C0", capsize=2, label="as-sampled / truth (±1σ)")
            xs, vs = _series(pts, "referred")
            if xs:
                ax.errorbar(xs, [v for v, _, _ in vs], yerr=_bars(vs), fmt="s", ms=3,
                            color="C1", capsize=2, label="referred to the sensor / truth (±1σ)")
            ax.set_xscale("log")
            ax.set_xlabel("read/update ratio f_r/f_u [1]")  # every panel: its unit
            ax.set_ylabel("k′/k [1]")
            ax.set_title(f"{TITLES.get(q, q)}: k′/k vs f_r/f_u", fontsize=8)
            ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=6.5,
                      frameon=False)  # outside the data
        lo = min(p.ratio for p in data.points)
        hi = max(p.ratio for p in data.points)
        ticks = [t for t in TICKS if lo / 1.5 <= t <= hi * 1.5]
        for ax in axes:
            ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
            ax.xaxis.set_minor_formatter(NullFormatter())
        return to_svg(fig, fig.get_label(), adjust={"left": 0.07, "right": 0.64,
                                                    "bottom": 0.4 / fig.get_figheight(),
                                                    "top": 1 - 0.3 / fig.get_figheight(),
                                                    "hspace": 0.6})
