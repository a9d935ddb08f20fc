"""The mismatch campaign's figure data: k′/k of N, K and the band density against f_r/f_u.

For every analysed run with a read/update ratio (``mismatch_ratio``) whose stored bench
configuration states the sensor's noise (the ``simulator:`` section of the bench as the run
file keeps it: ``sensor.noise.<axis>.white_ug_rthz`` one-sided, ``random_walk_ug_rts``), each
quantity is divided by that truth: the as-sampled metric (``noise_density``,
``velocity_random_walk``, ``acceleration_random_walk``) and the referred one (``…_sensor``),
with their intervals. The truth of N and the density includes the ADXL346's output rounding
(q²/12 per update, q = 1 LSB, 2 where the datasheet forces the LSB to 0;
:mod:`benchctl.bench.adxl346`): it is part of what the sensor outputs.

The law's curves (:func:`benchctl.analysis.mismatch.mismatch_law`, fit with N and K, burst
reads) are drawn per ODR only over the ratios that ODR's runs span, with each ratio's own fit
τ points (:func:`benchctl.analysis.mismatch.fit_taus`: the run length, the analysis settings'
grid, the fit starting at ``fit_min_updates`` update periods from 2 frames per update on) and
density band. Nothing is made when fewer than :data:`MIN_RATIOS` distinct ratios are there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from benchctl.analysis import AnalysisSettings
from benchctl.analysis.mismatch import SensorNoise, fit_taus, mismatch_law
from benchctl.bench import adxl346
from benchctl.report.model import MismatchCampaign, MismatchCurve, MismatchPoint, RunReport

#: fewest distinct f_r/f_u (3 significant digits) for the figure
MIN_RATIOS = 3
CURVE_POINTS = 40
#: plotted quantity -> (as-sampled metric, referred metric, law key)
QUANTITIES: dict[str, tuple[str, str, str]] = {
    "noise_density": ("noise_density", "noise_density_sensor", "density"),
    "velocity_random_walk": ("velocity_random_walk", "velocity_random_walk_sensor", "N"),
    "acceleration_random_walk": ("acceleration_random_walk", "acceleration_random_walk_sensor",
                                 "K"),
}


def truth_of(run: RunReport) -> dict[str, float] | None:
    """The stored bench's configured noise of the run's axis, µg units: ``noise_density``
    (one-sided, with the rounding), ``velocity_random_walk`` (N = that / √2),
    ``acceleration_random_walk`` (K, None when not configured); None when not stated."""
    noise = ((run.bench.get("simulator") or {}).get("sensor") or {}).get("noise") or {}
    axis_noise = noise.get(run.settings.get("axis"))
    f_u = run.metrics.get("predicted_update_rate")
    if not isinstance(axis_noise, dict) or "white_ug_rthz" not in axis_noise or not f_u:
        return None
    s = run.settings
    lsb_g = 1.0 / adxl346.lsb_per_g(int(s["range_g"]), bool(s["full_res"]))
    q = 2.0 * lsb_g if adxl346.lsb_forced_zero(float(s["odr_hz"]), int(s["range_g"]),
                                               bool(s["full_res"])) else lsb_g
    n_cfg = float(axis_noise["white_ug_rthz"]) / math.sqrt(2.0)
    n = math.sqrt(n_cfg**2 + (q * 1e6) ** 2 / 12.0 / float(f_u))
    k = axis_noise.get("random_walk_ug_rts")
    return {"noise_density": math.sqrt(2.0) * n, "velocity_random_walk": n,
            "acceleration_random_walk": float(k) if k else math.nan}


def _over(run: RunReport, metric: str, truth: float
          ) -> tuple[float, float | None, float | None] | None:
    v = run.metrics.get(metric)
    if v is None or not math.isfinite(truth) or truth <= 0:
        return None
    u = run.uncertainty.get(metric)
    lo = None if u is None or u.low is None else u.low / truth
    hi = None if u is None or u.high is None else u.high / truth
    return float(v) / truth, lo, hi


def _points(runs: Sequence[RunReport]) -> tuple[list[MismatchPoint], dict[int, dict[str, float]]]:
    points: list[MismatchPoint] = []
    truths: dict[int, dict[str, float]] = {}
    for r in runs:
        ratio, truth = r.metrics.get("mismatch_ratio"), truth_of(r)
        if ratio is None or truth is None:
            continue
        truths[r.index] = truth
        u = r.uncertainty.get("mismatch_ratio")
        label = f"axis {r.settings.get('axis', '?')}, {r.settings.get('read_mode', '?')}"
        for q, (metric, referred, _law) in QUANTITIES.items():
            points.append(MismatchPoint(q, r.index, float(ratio), None if u is None else u.stderr,
                                        _over(r, metric, truth[q]), _over(r, referred, truth[q]),
                                        label))
    return points, truths


def _curve(group: list[RunReport], truth: dict[str, float], settings: AnalysisSettings,
           lo: float, hi: float) -> MismatchCurve:
    run = group[0]
    f_u = float(run.metrics["predicted_update_rate"])  # type: ignore[arg-type]
    duration = float(run.metrics.get("duration") or 60.0)
    k = truth["acceleration_random_walk"]
    sensor = SensorNoise(N=truth["velocity_random_walk"] * 1e-6,
                         K=k * 1e-6 if math.isfinite(k) else 0.0)
    terms = ("N", "K") if sensor.K > 0 else ("N",)
    ratios = np.geomspace(lo, hi, CURVE_POINTS) if hi > lo else np.array([lo])
    out: dict[str, list[float]] = {q: [] for q in QUANTITIES}
    for r in ratios:
        f_r = float(r) * f_u
        n = max(int(duration * f_r), 64)
        tau = fit_taus(n, f_r, tau_min_s=settings.fit_min_updates / f_u if r >= 2 else None,
                       tau_max_s=settings.fit_max_tau_s, grid=settings.tau_grid,
                       per_decade=settings.tau_per_decade,
                       cap_fraction=settings.tau_cap_fraction)
        a, b = settings.density_band_fraction
        nyq = min(f_r, f_u) / 2.0
        law = mismatch_law(sensor, f_r, f_u, tau_s=tau, n_frames=n, fitted_terms=terms,
                           band_hz=(a * nyq, b * nyq), nperseg=settings.nperseg)
        for q, (_m, _ref, key) in QUANTITIES.items():
            value = law.density_ratio if key == "density" else law.k_ratio.get(key)
            out[q].append(math.nan if value is None else float(value))
    label = f"law, ODR {run.settings.get('odr_hz')} Hz (f_u {f_u:.5g} Hz, {duration:.3g} s)"
    return MismatchCurve(label, ratios, {q: np.asarray(v) for q, v in out.items()})


def mismatch_campaign(runs: Sequence[RunReport], settings: dict[str, Any]
                      ) -> MismatchCampaign | None:
    """The figure data of ``runs`` (module docstring), None when they do not span the ratio
    (fewer than :data:`MIN_RATIOS` distinct f_r/f_u with a stated truth)."""
    points, truths = _points([r for r in runs if r.ok])
    ratios = {float(f"{p.ratio:.3g}") for p in points}
    if len(ratios) < MIN_RATIOS:
        return None
    s = AnalysisSettings.model_validate(settings)
    by_odr: dict[Any, list[RunReport]] = {}
    for r in runs:
        if r.index in truths:
            by_odr.setdefault(r.settings.get("odr_hz"), []).append(r)
    curves = []
    for group in by_odr.values():
        rs = [float(r.metrics["mismatch_ratio"]) for r in group]  # type: ignore[arg-type]
        curves.append(_curve(group, truths[group[0].index], s, min(rs), max(rs)))
    notes = ["bars: each run's own 1σ interval (the analysis provides no Monte-Carlo spread "
             "over seeds)"]
    withheld = sorted({p.run_index for p in points if p.as_sampled and p.referred is None})
    if withheld:
        notes.append(f"runs {', '.join(map(str, withheld))}: no referred value (withheld or "
                     "not referable; see each run's notes)")
    return MismatchCampaign(
        tuple(QUANTITIES), points, curves,
        "configured noise of the stored bench (simulator section) + the ADXL346's 1-LSB "
        "output rounding", notes)
