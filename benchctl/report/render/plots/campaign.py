"""Campaign-level figures: every run's ADEV and ASD on one plot, noise terms vs a swept setting.

Overlays use each run's full-resolution curves (:mod:`benchctl.report.compute.curves`), ASDs reduced
by mean power in log bins (level preserved). Noise terms are drawn one unit per axis:
densities (µg/√Hz) and levels (µg) on separate panels.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize, to_rgba

from benchctl.report.model import RunReport
from benchctl.report.render.plots.run import _curve, _figure, reduce_for_plot, to_svg
from benchctl.report.tables import sweep_param

#: units of the sweep axes, for axis labels ("setting" for categorical ones)
PARAM_UNITS = {"odr_hz": "Hz", "usart_baud": "bit/s", "spi_hz": "Hz", "range_g": "g"}
#: the noise terms drawn vs a swept setting: the band density beside the white density of the
#: fit (one-sided, N·√2: the same convention, so the µg/√Hz panel compares like with like; N
#: itself is √2 below both and is in the run tables)
NOISE_METRICS = ("noise_density", "white_noise_density", "bias_instability", "adev_min",
                 "acceleration_random_walk")
MAX_OVERLAY_RUNS = 40
#: width (inches) of a campaign figure: the page's (1200 px at 96 px/in ≈ 12.5 in, less margins)
PAGE_WIDTH = 11.5
#: the colour map keyed to a swept setting (perceptually uniform: no colour repeats)
CMAP = "viridis"


def param_label(param: str) -> str:
    """``usart_baud [bit/s]``; categorical settings: ``read_mode [setting]``."""
    return f"{param} [{PARAM_UNITS.get(param, 'setting')}]"


def run_label(run: RunReport, params: Sequence[str]) -> str:
    """A legend label naming the run by its swept settings."""
    bits = [f"{p}={run.settings[p]}" for p in params if p in run.settings]
    return f"#{run.index} " + (", ".join(bits) if bits else run.run_id)


def run_colours(runs: Sequence[RunReport], param: str | None
                ) -> tuple[list[tuple[float, ...]], Any]:
    """A colour per run keyed to its value of ``param`` (a numeric setting: on a linear
    scale of its values; a categorical one or None: its rank), and the ScalarMappable of the
    colour bar (its ticks: the values)."""
    values = [r.settings.get(param) if param else r.index for r in runs]
    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
    levels = sorted(set(values), key=(float if numeric else str))  # type: ignore[arg-type]
    keys = [float(v) for v in values] if numeric else [float(levels.index(v)) for v in values]
    lo, hi = (min(keys), max(keys)) if keys else (0.0, 1.0)
    norm = Normalize(lo, hi if hi > lo else lo + 1.0)
    cmap = colormaps[CMAP]
    mappable = ScalarMappable(norm=norm, cmap=cmap)
    mappable.set_array([])
    mappable.levels = levels if not numeric else None  # type: ignore[attr-defined]
    return [cmap(norm(k)) for k in keys], mappable


def colour_bar(fig: Any, mappable: Any, param: str | None, rect: tuple[float, ...]) -> None:
    """A colour bar of ``mappable`` in ``rect`` (figure fraction), labelled with the setting
    and its unit; a categorical setting's ticks are its values."""
    bar = fig.colorbar(mappable, cax=fig.add_axes(rect))
    levels = getattr(mappable, "levels", None)
    if levels is not None:
        bar.set_ticks(range(len(levels)), labels=[str(v) for v in levels])
    bar.set_label(param_label(param) if param else "run index [1]")


def _linestyles(runs: Sequence[RunReport], param: str | None, params: Sequence[str]
                ) -> tuple[list[str], dict[str, str]]:
    """A line style per run for the swept settings other than ``param`` (one style per
    combination, at most 4 distinct), and the legend text of each style."""
    others = [p for p in params if p != param]
    combos = [", ".join(f"{p}={r.settings.get(p)}" for p in others) for r in runs]
    order = sorted(set(combos))
    styles = ("-", "--", ":", "-.")
    per_run = [styles[order.index(c) % len(styles)] for c in combos]
    legend = {} if len(order) < 2 else {c: styles[i % len(styles)] for i, c in enumerate(order)}
    return per_run, legend


def _overlay(runs: Sequence[RunReport], params: Sequence[str], kind: str) -> str | None:
    """Every run's curve, coloured by the swept setting with a colour bar (and a line style per
    combination of the other swept settings); runs of which nothing differs (≤ 10, e.g.
    compare's A and B) each get a colour and a legend entry instead."""
    good = [r for r in runs if r.ok and kind in r.curves][:MAX_OVERLAY_RUNS]
    if len(good) < 2:
        return None
    param = sweep_param(list(good))
    named = param is None and len(good) <= 10  # nothing swept (compare's A/B): a legend
    colours, mappable = run_colours(good, param)
    if named:
        colours = [to_rgba(f"C{i}") for i in range(len(good))]
    styles, style_legend = _linestyles(good, param, params)
    with _figure(f"overlay-{kind}", width=PAGE_WIDTH, height=4.2) as fig:
        ax = fig.add_subplot()
        for r, colour, style in zip(good, colours, styles, strict=True):
            if kind == "adev":
                cols = _curve(r, "adev", "tau_s", "adev_g", "ci_low_g", "ci_high_g")
                if cols is None:
                    continue
                tau, dev, lo, hi = cols
                ok = np.isfinite(dev) & (dev > 0)
                band = ok & np.isfinite(lo) & np.isfinite(hi) & (lo > 0)
                if np.any(band):
                    ax.fill_between(tau[band], lo[band] * 1e6, hi[band] * 1e6, color=colour,
                                    alpha=0.18, lw=0)
                ax.loglog(tau[ok], dev[ok] * 1e6, style, lw=0.9, color=colour,
                          label=run_label(r, params) if named else None)
            else:
                f, a = _curve(r, "psd", "f_hz", "asd_ug_rthz") or (None, None)
                keep = f > 0
                fx, ay = reduce_for_plot(f[keep], a[keep], 400)
                ax.loglog(fx, ay, style, lw=0.6, color=colour,
                          label=run_label(r, params) if named else None)
        what = f"colour: its {param or 'run index'}"
        if kind == "adev":
            if not named:
                ax.plot([], [], "-", color="0.3", lw=0.9,
                        label=f"a run's Allan deviation ({what})")
            ax.fill_between([], [], [], color="0.3", alpha=0.18, lw=0,
                            label="its confidence interval (band)")
            ax.set_xlabel("τ [s]")
            ax.set_ylabel("σ(τ) [µg]")
            ax.set_title(f"Allan deviation of {len(good)} runs with confidence intervals")
        else:
            if not named:
                ax.plot([], [], "-", color="0.3", lw=0.6, label=f"a run's ASD ({what})")
            ax.set_xlabel("frequency [Hz]")
            ax.set_ylabel("ASD [µg/√Hz]")
            ax.set_title(f"amplitude spectral density of {len(good)} runs (mean-power log bins)")
        for text, style in style_legend.items():
            ax.plot([], [], style, color="0.3", lw=0.9, label=text)
        ax.legend(loc="upper left", bbox_to_anchor=(1.02 if named else 1.12, 1.0), fontsize=7,
                  frameon=False)
        if not named:
            colour_bar(fig, mappable, param, (0.705, 0.13, 0.013, 0.77))
        return to_svg(fig, fig.get_label(),
                      adjust={"left": 0.07, "right": 0.69, "bottom": 0.13, "top": 0.9})


def overlay_adev_svg(runs: Sequence[RunReport], params: Sequence[str]) -> str | None:
    """Every analysed run's Allan deviation on one plot (needs ≥ 2 runs)."""
    return _overlay(runs, params, "adev")


def overlay_asd_svg(runs: Sequence[RunReport], params: Sequence[str]) -> str | None:
    """Every analysed run's ASD on one plot (needs ≥ 2 runs)."""
    return _overlay(runs, params, "psd")


def noise_vs_param_svg(runs: Sequence[RunReport], param: str,
                       unit_of: Callable[[str], str]) -> str | None:
    """Noise terms vs one swept setting, each with its error bar (1σ or the metric's interval);
    a fit term the data do not support as its upper bound (open ▽); one panel per unit
    (µg/√Hz, µg, µg/√s)."""
    def has(r: RunReport, m: str) -> bool:
        u = r.uncertainty.get(m)
        return r.metrics.get(m) is not None or (u is not None and u.upper_bound is not None)

    present = [m for m in NOISE_METRICS if any(has(r, m) for r in runs)]
    if not present:
        return None
    by_unit: dict[str, list[str]] = defaultdict(list)
    for m in present:
        by_unit[unit_of(m)].append(m)
    values = sorted({r.settings[param] for r in runs if param in r.settings}, key=str)
    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
    with _figure(f"noise-vs-{param}", width=PAGE_WIDTH, height=4.2) as fig:
        axes = fig.subplots(1, len(by_unit), squeeze=False)[0]
        for ax, (unit, metrics) in zip(axes, sorted(by_unit.items()), strict=True):
            for i, m in enumerate(metrics):
                xs, ys, es, bx, by = [], [], [], [], []
                for r in runs:
                    if param not in r.settings:
                        continue
                    x = r.settings[param] if numeric else values.index(r.settings[param])
                    v, u = r.metrics.get(m), r.uncertainty.get(m)
                    if v is not None:
                        xs.append(x)
                        ys.append(v)
                        es.append(r.error_bar(m))
                    elif u is not None and u.upper_bound is not None:
                        bx.append(x)
                        by.append(u.upper_bound)
                if xs:
                    ax.errorbar(xs, ys, yerr=[list(e) for e in zip(*es, strict=True)],
                                fmt="o", ms=4, color=f"C{i}", capsize=2, label=m)
                if bx:
                    ax.plot(bx, by, "v", ms=5, mfc="none", color=f"C{i}",
                            label=f"{m}: upper bound (not supported)")
            if not numeric:
                ax.set_xticks(range(len(values)), [str(v) for v in values])
            ax.set_yscale("log")
            ax.set_xlabel(param_label(param))
            ax.set_ylabel(f"noise term [{unit}]")
            ax.set_title(f"noise terms [{unit}] vs {param}")
            ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.2), fontsize=6.5,
                      frameon=False)  # below the panel: outside the data
        return to_svg(fig, fig.get_label(), adjust={"left": 0.07, "right": 0.98,
                                                    "bottom": 0.36, "top": 0.92, "wspace": 0.3})

