"""Campaign-level figures: every run's ADEV and ASD on one plot, noise terms vs a swept setting.

Overlays use each run's full-resolution curves (:mod:`benchctl.report.compute.curves`), ASDs reduced
by mean power in log bins (level preserved). Noise terms are drawn one unit per axis:
densities (µg/√Hz) and levels (µg) on separate panels.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Sequence

from benchctl.report.model import RunReport
from benchctl.report.render.plots.run import _curve, _figure, error_of, reduce_for_plot, to_svg

#: units of the sweep axes, for axis labels ("setting" for categorical ones)
PARAM_UNITS = {"odr_hz": "Hz", "usart_baud": "bit/s", "spi_hz": "Hz", "range_g": "g"}
NOISE_METRICS = ("noise_density", "velocity_random_walk", "bias_instability", "adev_min",
                 "acceleration_random_walk")
MAX_OVERLAY_RUNS = 40


def param_label(param: str) -> str:
    """``usart_baud [bit/s]``; categorical settings: ``read_mode [setting]``."""
    return f"{param} [{PARAM_UNITS.get(param, 'setting')}]"


def run_label(run: RunReport, params: Sequence[str]) -> str:
    """A legend label naming the run by its swept settings."""
    bits = [f"{p}={run.settings[p]}" for p in params if p in run.settings]
    return f"#{run.index} " + (", ".join(bits) if bits else run.run_id)


def _overlay(runs: Sequence[RunReport], params: Sequence[str], kind: str) -> str | None:
    good = [r for r in runs if r.ok and kind in r.curves][:MAX_OVERLAY_RUNS]
    if len(good) < 2:
        return None
    with _figure(f"overlay-{kind}", height=3.6) as fig:
        ax = fig.add_subplot()
        for i, r in enumerate(good):
            if kind == "adev":
                tau, dev = _curve(r, "adev", "tau_s", "adev_g") or (None, None)
                ax.loglog(tau, dev * 1e6, "-", lw=0.8, color=f"C{i % 10}",
                          label=run_label(r, params))
            else:
                f, a = _curve(r, "psd", "f_hz", "asd_ug_rthz") or (None, None)
                keep = f > 0
                fx, ay = reduce_for_plot(f[keep], a[keep], 400)
                ax.loglog(fx, ay, "-", lw=0.6, color=f"C{i % 10}", label=run_label(r, params))
        if kind == "adev":
            ax.set_xlabel("τ [s]")
            ax.set_ylabel("σ(τ) [µg]")
            ax.set_title(f"Allan deviation of {len(good)} runs")
        else:
            ax.set_xlabel("frequency [Hz]")
            ax.set_ylabel("ASD [µg/√Hz]")
            ax.set_title(f"amplitude spectral density of {len(good)} runs (mean-power log bins)")
        ax.legend(loc="best", fontsize=5, ncol=2 if len(good) > 8 else 1)
        return to_svg(fig, fig.get_label())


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
    with _figure(f"noise-vs-{param}", width=6.4 if len(by_unit) == 1 else 7.6) as fig:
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
                        es.append(error_of(r, m))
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
            ax.legend(loc="best", fontsize=6)
        fig.subplots_adjust(wspace=0.35)
        return to_svg(fig, fig.get_label())

