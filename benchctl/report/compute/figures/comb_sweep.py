"""Comb spacing vs achieved USART baud: the measured spacing per run, the bench profile's
predicted beat (and read-synchronous comb spacing where it differs) over a fine baud grid, and
the ratio measured / predicted per run with its 1σ.

Runs are grouped by setup (ODR, SPI clock, read mode, pacing, frame format); each group's
curves come from :func:`benchctl.bench.timing.predict` over :data:`BEAT_GRID_POINTS` requested
bauds spanning its runs. A run's measured value is its PSD comb spacing ``peak_spacing``, else
its measured ``beat`` (torn events). The ratio is ``peak_spacing`` / ``expected_peak_spacing``
(the spacing a read-synchronous comb has, from the measured update rate), else over the
profile's predicted comb spacing at the run's baud; its 1σ is the measured spacing's only (the
expected spacing has no uncertainty computed). Runs without a comb have no ratio. Nothing is
made when fewer than 2 distinct bauds are swept.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from typing import Any

import numpy as np

from benchctl.bench import timing
from benchctl.bench.config import BenchConfig, Profile
from benchctl.report.model import CombCurve, CombPoint, CombSweep, RunReport

BEAT_GRID_POINTS = 600
#: the settings a group of runs shares: (label, unit)
GROUP_FIELDS = (("ODR", " Hz"), ("SPI", " Hz"), ("read", ""), ("pacing", ""), ("frames", ""))


def _profile(run: RunReport) -> Profile:
    return BenchConfig.model_validate(run.bench).profile if run.bench else Profile()


def _curve(group: str, profile: Profile, key: tuple[Any, ...], lo: float, hi: float
           ) -> CombCurve:
    odr, spi, mode, pacing, fmt = key
    xs, ys, zs = [], [], []
    for b in np.linspace(lo, hi, BEAT_GRID_POINTS):
        try:
            p = timing.predict(profile, odr, float(b), spi, mode, pacing, fmt)
        except ValueError:
            continue
        xs.append(p.achieved_baud)
        ys.append(p.beat_hz)
        zs.append(p.comb_spacing_hz)
    order = np.argsort(xs)
    x, y, z = (np.asarray(v, dtype=float)[order] for v in (xs, ys, zs))
    differs = z.size and np.any(np.abs(z - y) > 0.01 * np.maximum(y, 1e-12))
    return CombCurve(group, x, y, z if differs else None)


def _point(run: RunReport, group: str, profile: Profile, key: tuple[Any, ...]
           ) -> CombPoint | None:
    name = "peak_spacing" if run.metrics.get("peak_spacing") else "beat"
    v = run.metrics.get(name)
    if v is None:
        return None
    baud = timing.achieved_baud(run.settings["usart_baud"], profile.mcu.usart_clock_hz)
    measured = float(v)
    predicted, p_metric = None, None
    if name == "peak_spacing":
        expected = run.metrics.get("expected_peak_spacing")
        if expected:
            predicted, p_metric = float(expected), "expected_peak_spacing"
        else:
            odr, spi, mode, pacing, fmt = key
            try:
                p = timing.predict(profile, odr, float(run.settings["usart_baud"]), spi, mode,
                                   pacing, fmt)
            except ValueError:
                p = None
            if p is not None and p.comb_spacing_hz > 0:
                predicted, p_metric = p.comb_spacing_hz, "predicted comb spacing (profile)"
    ratio = ratio_err = None
    err = run.error_bar(name)
    if predicted:
        ratio = measured / predicted
        ratio_err = max(err) / predicted
    return CombPoint(run.index, group, baud, measured, name, err, predicted, p_metric, ratio,
                     ratio_err)


def _group_label(key: tuple[Any, ...], keys: list[tuple[Any, ...]]) -> str:
    """``ODR 3200 Hz``, plus each other setting that differs between the groups (so no two
    groups share a label)."""
    odr = key[0]
    words = [f"ODR {odr:g} Hz"]
    for i, (name, unit) in enumerate(GROUP_FIELDS[1:], 1):
        if len({k[i] for k in keys}) > 1:
            v = key[i]
            words.append(f"{name} {v:g}{unit}" if isinstance(v, int | float) else f"{name} {v}")
    return ", ".join(words)


def comb_sweep(runs: Sequence[RunReport]) -> CombSweep | None:
    """The figure data of the analysed ``runs`` (module docstring), None without a baud sweep."""
    groups: dict[tuple[Any, ...], list[RunReport]] = defaultdict(list)
    for r in runs:
        s = r.settings
        if r.ok and "usart_baud" in s and "odr_hz" in s:
            key = (s["odr_hz"], s.get("spi_hz", 2.25e6), s.get("read_mode", "pair"),
                   s.get("pacing", "tc"), s.get("frame_format", "paper"))
            groups[key].append(r)
    bauds = {r.settings["usart_baud"] for g in groups.values() for r in g}
    if not groups or len(bauds) < 2:
        return None
    points, curves = [], []
    for key, members in sorted(groups.items(), key=lambda kv: tuple(map(str, kv[0]))):
        group = _group_label(key, list(groups))
        prof = _profile(members[0])
        b = np.array([m.settings["usart_baud"] for m in members], dtype=float)
        pad = 0.02 * (b.max() - b.min()) + 1.0
        curves.append(_curve(group, prof, key, b.min() - pad, b.max() + pad))
        points += [p for m in members if (p := _point(m, group, prof, key)) is not None]
    notes = []
    missing = sorted(p.run_index for p in points if p.ratio is None)
    if missing:
        notes.append(f"runs {', '.join(map(str, missing))}: no comb in the PSD (the measured "
                     "beat is shown), no ratio")
    return CombSweep(points, curves, notes)
