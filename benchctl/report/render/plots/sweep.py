"""Campaign figures over a sweep: update rate vs configured ODR, comb spacing vs achieved USART
baud with the predicted-beat curve (:func:`benchctl.bench.timing.predict` over a fine baud
grid). Each measured point with its error bar (1σ, or the bound of the paper's formula).
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np

from benchctl.bench import timing
from benchctl.bench.config import BenchConfig, Profile
from benchctl.report.model import RunReport
from benchctl.report.render.plots.run import _figure, error_of, to_svg

BEAT_GRID_POINTS = 600


def _profile(run: RunReport) -> Profile:
    return BenchConfig.model_validate(run.bench).profile if run.bench else Profile()


def _points(runs: list[RunReport], x_key: str, metrics: tuple[str, ...]
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x setting, y = the first of ``metrics`` a run has, (2, n) error bars) per run."""
    xs, ys, es = [], [], []
    for r in runs:
        name = next((m for m in metrics if r.metrics.get(m) is not None), None)
        if name is not None and x_key in r.settings:
            xs.append(float(r.settings[x_key]))
            ys.append(float(r.metrics[name]))  # type: ignore[arg-type]
            es.append(error_of(r, name))
    return np.asarray(xs), np.asarray(ys), np.asarray(es, dtype=float).reshape(-1, 2).T


def rate_vs_odr_svg(runs: list[RunReport]) -> str | None:
    """Measured update rate (phase-connected fit, else the torn-event beat's; 1σ bars) and
    the paper's actual update rate (integer repeats; bars: its bound) vs configured ODR,
    with nominal and predicted lines."""
    odr, rate, err = _points(runs, "odr_hz", ("update_rate", "update_rate_beat"))
    podr, paper, perr = _points(runs, "odr_hz", ("actual_update_rate",))
    if not odr.size and not podr.size:
        return None
    grid = np.unique(np.concatenate([odr, podr]))
    predicted = [timing.update_rate_hz(o, _profile(runs[0]).sensor.odr_clock_factor) for o in grid]
    with _figure("rate-vs-odr") as fig:
        ax = fig.add_subplot()
        ax.plot(grid, grid, ":", color="0.5", label="nominal ODR")
        ax.plot(grid, predicted, "--", color="C2", label="predicted (profile clock factor)")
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
        ax.legend(loc="best", fontsize=7)
        return to_svg(fig, fig.get_label())


def _beat_curve(profile: Profile, odr: float, spi: float, read_mode: Any, pacing: Any,
                frame_format: Any, lo: float, hi: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(achieved baud, predicted beat Hz, predicted read-synchronous comb spacing Hz) over a
    fine requested-baud grid; the comb spacing differs from the beat where reads oversample
    (:mod:`benchctl.analysis.comb.expect`)."""
    xs, ys, zs = [], [], []
    for b in np.linspace(lo, hi, BEAT_GRID_POINTS):
        try:
            p = timing.predict(profile, odr, float(b), spi, read_mode, pacing, frame_format)
        except ValueError:
            continue
        xs.append(p.achieved_baud)
        ys.append(p.beat_hz)
        zs.append(p.comb_spacing_hz)
    order = np.argsort(xs)
    return np.asarray(xs)[order], np.asarray(ys)[order], np.asarray(zs)[order]


def peaks_vs_baud_svg(runs: list[RunReport]) -> str | None:
    """Detected peak spacing vs achieved baud, with the predicted beat curve per ODR group."""
    groups: dict[tuple[Any, ...], list[RunReport]] = defaultdict(list)
    for r in runs:
        s = r.settings
        if "usart_baud" in s and "odr_hz" in s:
            key = (s["odr_hz"], s.get("spi_hz", 2.25e6), s.get("read_mode", "pair"),
                   s.get("pacing", "tc"), s.get("frame_format", "paper"))
            groups[key].append(r)
    bauds_all = {r.settings["usart_baud"] for r in runs if "usart_baud" in r.settings}
    if not groups or len(bauds_all) < 2:
        return None
    with _figure("peaks-vs-baud", height=3.4) as fig:
        ax = fig.add_subplot()
        for i, (key, members) in enumerate(sorted(groups.items())):
            odr, spi, mode, pacing, fmt = key
            prof = _profile(members[0])
            bauds = np.array([m.settings["usart_baud"] for m in members], dtype=float)
            lo, hi = bauds.min(), bauds.max()
            pad = 0.02 * (hi - lo) + 1.0
            cx, cy, cz = _beat_curve(prof, odr, spi, mode, pacing, fmt, lo - pad, hi + pad)
            color = f"C{i % 10}"
            ax.plot(cx, cy, "-", lw=0.8, color=color, label=f"predicted beat, ODR {odr:g} Hz")
            if cz.size and np.any(np.abs(cz - cy) > 0.01 * np.maximum(cy, 1e-12)):
                ax.plot(cx, cz, ":", lw=0.9, color=color,
                        label=f"predicted read-synchronous comb spacing, ODR {odr:g} Hz")
            mx, my, me = [], [], []
            for m in members:  # the PSD comb spacing, else the measured beat (torn events)
                name = "peak_spacing" if m.metrics.get("peak_spacing") else "beat"
                v = m.metrics.get(name)
                if v is not None:
                    mx.append(timing.achieved_baud(m.settings["usart_baud"],
                                                   prof.mcu.usart_clock_hz))
                    my.append(v)
                    me.append(error_of(m, name))
            if mx:
                ax.errorbar(mx, my, yerr=np.asarray(me).T, fmt="o", ms=4, color=color,
                            capsize=2, label=f"measured comb spacing / beat (±1σ), ODR {odr:g} Hz")
        ax.set_xlabel("achieved USART baud [bit/s]")
        ax.set_ylabel("comb spacing (peak interval) [Hz]")
        ax.set_title("comb spacing vs achieved baud (sample PSD comb, else torn-event comb)")
        ax.legend(loc="best", fontsize=6)
        return to_svg(fig, fig.get_label())


def swept_parameters(runs: list[RunReport]) -> list[str]:
    """Run settings that take more than one value across the runs (excluding repeat)."""
    keys: dict[str, set[Any]] = defaultdict(set)
    for r in runs:
        for k, v in r.settings.items():
            if k not in ("repeat", "capture") and isinstance(v, int | float | str):
                keys[k].add(v)
    return [k for k in ("odr_hz", "usart_baud", "spi_hz", "axis", "read_mode", "pacing",
                        "range_g", "full_res") if len(keys.get(k, ())) > 1]
