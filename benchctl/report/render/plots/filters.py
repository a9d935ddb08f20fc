"""Figures of the noise-reduction filters, per run, as inline SVG (data from the run's curves).

* ``filter-adev``: the Allan deviation of the analysed record (raw, unfiltered) and of each
  filter's output, with their confidence intervals; each IEEE 952 fit is drawn only over the τ
  range it was fitted on — a filter's from the τ where it has settled (``settled_tau_s`` of
  its row in ``RunReport.filters``, marked by a dotted vertical line in its colour).
* ``filter-asd``: the ASD of the raw record and of each filter's output on log axes, reduced to
  log bins by mean power (:mod:`benchctl.report.reduce`: levels and slopes are kept).
* ``filter-response-<i>``: filter ``i``'s measured step response, gain |H(f)| with the noise
  ASD ratio, and group delay (:func:`benchctl.analysis.filters.filter_response`, as measured:
  points picked by index, never smoothed). The group delay is drawn where |H| ≥
  :data:`GROUP_DELAY_MIN_GAIN` of its low-frequency value: above the pass band the phase of a
  near-zero H carries no delay.

Curves are labelled with the filter's label (:func:`benchctl.analysis.filters.filter_label`,
or the spec's ``label``).
"""

from __future__ import annotations

import re

import numpy as np

from benchctl.report.model import RunReport
from benchctl.report.render.plots.run import (
    RUN_WIDTH,
    _figure,
    legend_below,
    reduce_for_plot,
    to_svg,
)
from benchctl.report.render.plots.run import _curve as _cols

UG = 1e6
#: group delay is drawn where |H| is at least this fraction of its low-frequency value
GROUP_DELAY_MIN_GAIN = 0.1
_FILTER_RE = re.compile(r"^adev_filter(\d+)$")
RAW_LABEL = "raw (unfiltered)"


def filter_indices(run: RunReport) -> list[int]:
    """Indices ``i`` of the run's ``adev_filter<i>`` curves, in order."""
    found = [int(m.group(1)) for name in run.curves for m in [_FILTER_RE.match(name)] if m]
    return sorted(found)


def _label(run: RunReport, i: int) -> str:
    return str(run.curves[f"adev_filter{i}"].attrs.get("filter", f"filter {i}"))


def settled_tau(run: RunReport, i: int) -> float | None:
    """The τ (s) filter ``i``'s output is fitted from (its row's ``settled_tau_s``)."""
    rows = run.filters[1:]
    if i >= len(rows):
        return None
    v = rows[i].get("settled_tau_s")
    return None if v is None else float(v)


def _adev_line(ax, run: RunReport, suffix: str, label: str, color: str) -> None:
    """One ADEV (µg) with its CI band and its IEEE 952 fit over its fit range only."""
    cols = _cols(run, f"adev{suffix}", "tau_s", "adev_g", "ci_low_g", "ci_high_g")
    if cols is None:
        return
    tau, dev, lo, hi = cols
    ok = np.isfinite(dev) & (dev > 0)
    band = ok & np.isfinite(lo) & np.isfinite(hi) & (lo > 0)
    if np.any(band):
        ax.fill_between(tau[band], lo[band] * UG, hi[band] * UG, color=color, alpha=0.15, lw=0)
    ax.loglog(tau[ok], dev[ok] * UG, "o-", ms=2, lw=0.8, color=color, label=label)
    fit = _cols(run, f"fit_ieee952{suffix}", "tau_s", "adev_g")
    if fit is not None and fit[0].size:
        good = np.isfinite(fit[1]) & (fit[1] > 0)
        ax.loglog(fit[0][good], fit[1][good] * UG, "--", lw=0.9, color=color)


def filter_adev_svg(run: RunReport) -> str | None:
    """ADEV of the raw record and of each filter's output, CIs, fits over their τ range."""
    idx = filter_indices(run)
    if not idx or "adev" not in run.curves:
        return None
    with _figure(f"filter-adev-{run.run_id}", width=RUN_WIDTH, height=3.6) as fig:
        ax = fig.add_subplot()
        _adev_line(ax, run, "", RAW_LABEL, "C0")
        for k, i in enumerate(idx):
            _adev_line(ax, run, f"_filter{i}", _label(run, i), f"C{(k + 1) % 10}")
            settled = settled_tau(run, i)
            if settled is not None:
                ax.axvline(settled, color=f"C{(k + 1) % 10}", lw=0.7, ls=":")
        ax.plot([], [], "--", color="0.3", lw=0.9,
                label="IEEE 952 fit, drawn over its fit τ range only")
        ax.plot([], [], ":", color="0.3", lw=0.7,
                label="filter settled: its terms are fitted from here on")
        ax.fill_between([], [], [], color="0.3", alpha=0.15, lw=0, label="confidence interval")
        ax.set_xlabel("τ [s]")
        ax.set_ylabel("σ(τ) [µg]")
        ax.set_title(f"run {run.run_id}: Allan deviation, raw vs each filter")
        return to_svg(fig, fig.get_label(), adjust=legend_below(fig, ax, ncol=2,
                                                                base_height=3.6))


def filter_asd_svg(run: RunReport) -> str | None:
    """ASD of the raw record and of each filter's output (log bins, mean power)."""
    idx = filter_indices(run)
    raw = _cols(run, "psd", "f_hz", "asd_ug_rthz")
    if not idx or raw is None:
        return None
    with _figure(f"filter-asd-{run.run_id}", width=RUN_WIDTH, height=3.6) as fig:
        ax = fig.add_subplot()
        series = [("", RAW_LABEL, "C0")] + [(f"_filter{i}", _label(run, i), f"C{(k + 1) % 10}")
                                           for k, i in enumerate(idx)]
        for suffix, label, color in series:
            cols = _cols(run, f"psd{suffix}", "f_hz", "asd_ug_rthz")
            if cols is None:
                continue
            f, a = cols
            keep = (f > 0) & np.isfinite(a) & (a > 0)
            fx, ay = reduce_for_plot(f[keep], a[keep])
            ax.loglog(fx, ay, lw=0.7, color=color, label=label)
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel("ASD [µg/√Hz]")
        ax.set_title(f"run {run.run_id}: ASD raw vs each filter (log bins, mean power)")
        return to_svg(fig, fig.get_label(), adjust=legend_below(fig, ax, ncol=2,
                                                                base_height=3.6))


def _fmt(v: object, unit: str) -> str:
    return "n/a" if v is None else f"{float(v):.3g} {unit}"  # type: ignore[arg-type]


def filter_response_svg(run: RunReport, i: int) -> str | None:
    """Filter ``i``: step response, |H(f)| and noise ASD ratio, group delay (as measured)."""
    step = _cols(run, f"step_filter{i}", "t_s", "response")
    tr = _cols(run, f"transfer_filter{i}", "f_hz", "gain", "asd_ratio", "group_delay_s")
    if step is None or tr is None:
        return None
    attrs = run.curves[f"transfer_filter{i}"].attrs
    label = _label(run, i) if f"adev_filter{i}" in run.curves else str(attrs.get("filter", i))
    with _figure(f"filter-response-{run.run_id}-{i}", width=9.6, height=3.4) as fig:
        a1, a2, a3 = fig.subplots(1, 3)
        t, s = step
        a1.plot(t, s, lw=0.8, color="C0", label="measured step response")
        a1.axvline(0.0, color="0.5", lw=0.6, ls=":", label="step edge")
        t50 = attrs.get("step_delay_s")
        if t50 is not None:
            a1.axvline(float(t50), color="C3", lw=0.7, ls="--",
                       label=f"50 % at {float(t50):.3g} s")
        a1.set_xlabel("time from the step [s]")
        a1.set_ylabel("output change / step [1]")
        a1.set_title("step response")
        a1.legend(loc="best", fontsize=5)
        f, gain, ratio, gd = tr
        pos = f > 0
        g_ok = pos & (gain > 0)
        r_ok = pos & (ratio > 0)
        a2.loglog(f[g_ok], gain[g_ok], lw=0.8, color="C0", label="|H(f)| (best linear fit)")
        a2.loglog(f[r_ok], ratio[r_ok], lw=0.8, color="C1", label="ASD out / in (noise)")
        bw = attrs.get("bandwidth_3db_hz")
        if bw is not None:
            a2.axvline(float(bw), color="C3", lw=0.7, ls="--", label=f"−3 dB {float(bw):.3g} Hz")
        a2.set_xlabel("frequency [Hz]")
        a2.set_ylabel("gain [1]")
        a2.set_title(f"gain; noise bandwidth {_fmt(attrs.get('noise_bandwidth_hz'), 'Hz')}")
        a2.legend(loc="best", fontsize=5)
        ref = float(np.mean(gain[: min(3, gain.size)])) if gain.size else 0.0
        sel = pos & (gain >= GROUP_DELAY_MIN_GAIN * ref) & np.isfinite(gd)
        a3.semilogx(f[sel], gd[sel], lw=0.8, color="C0", label="group delay −dφ/dω")
        d = attrs.get("delay_s")
        if d is not None:
            a3.axhline(float(d), color="C3", lw=0.7, ls="--", label=f"delay at DC {float(d):.3g} s")
        a3.set_xlabel("frequency [Hz]")
        a3.set_ylabel("group delay [s]")
        a3.set_title(f"group delay where |H| ≥ {GROUP_DELAY_MIN_GAIN:g}·|H(0)|")
        a3.legend(loc="best", fontsize=5)
        fig.suptitle(f"run {run.run_id}: {label} — delay and bandwidth (measured at "
                     f"N {_fmt(_ug(attrs.get('input_white_g_rthz')), 'µg/√Hz')}, "
                     f"K {_fmt(_ug(attrs.get('input_random_walk_g_rts')), 'µg/√s')})",
                     fontsize=8, y=1.0, va="top")
        fig.subplots_adjust(wspace=0.45)
        return to_svg(fig, fig.get_label())


def _ug(v: object) -> float | None:
    return None if v is None else float(v) * UG  # type: ignore[arg-type]


def filter_svgs(run: RunReport) -> dict[str, str]:
    """The run's filter figures (kind -> SVG text): ``filter-adev``, ``filter-asd`` and one
    ``filter-response-<i>`` per filter whose response was measured; {} without filters."""
    out: dict[str, str | None] = {"filter-adev": filter_adev_svg(run),
                                  "filter-asd": filter_asd_svg(run)}
    for i in filter_indices(run):
        out[f"filter-response-{i}"] = filter_response_svg(run, i)
    return {k: v for k, v in out.items() if v}
