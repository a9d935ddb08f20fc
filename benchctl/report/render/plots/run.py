"""Matplotlib figures of the report, returned as inline SVG text (no fonts or files needed).

Per run: time-series excerpt, amplitude spectral density with detected peaks and the
noise density (with its interval), the comb panel, the torn-event spectrum, Allan deviation
with confidence intervals and the fitted models (an inadequate IEEE 952 fit drawn dotted,
its legend saying so). The campaign figures are in :mod:`.sweep` and :mod:`.campaign`.
"""

from __future__ import annotations

import html
import io
import json
import re
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from benchctl.report.model import RunReport
from benchctl.report.reduce import reduce_mean_power

_RC = {
    "svg.fonttype": "path",  # glyphs as paths: the page needs no font
    "font.size": 8,
    "axes.grid": True,
    "grid.alpha": 0.3,
}
MAX_PLOT_POINTS = 1500
#: width (inches) of a run's figures with their legend below
RUN_WIDTH = 9.6


@contextmanager
def _figure(name: str, width: float = 6.4, height: float = 3.0) -> Iterator[Figure]:
    """A figure labelled ``name`` (its SVG ids are prefixed with it, see :func:`to_svg`)."""
    with plt.rc_context({**_RC, "svg.hashsalt": name}):
        fig = plt.figure(figsize=(width, height))
        fig.set_label(name)
        try:
            yield fig
        finally:
            plt.close(fig)


_ID_RE = re.compile(r'(\bid="|url\(#|href="#)([^")]+)')


#: the subplot margins of a figure whose legend is inside its axes
DEFAULT_ADJUST = {"left": 0.11, "right": 0.98, "bottom": 0.15, "top": 0.9}


def to_svg(fig: Figure, prefix: str, adjust: dict[str, float] | None = None) -> str:
    """The figure as an ``<svg>`` element (XML prolog and DOCTYPE stripped).

    Every element id (and each reference to one) gets ``prefix``, so several inline SVGs in
    one page never share an id. ``data-axes`` holds, per axes, its labels, title and legend
    entries as JSON (the glyphs are paths), ``data-colorbars`` the label of each colour bar.
    ``adjust``: the subplot margins (default :data:`DEFAULT_ADJUST`; fixed: no extra draw).
    """
    buf = io.StringIO()
    fig.subplots_adjust(**(adjust or DEFAULT_ADJUST))
    fig.savefig(buf, format="svg", metadata={"Date": None})
    text = buf.getvalue()
    text = text[text.index("<svg"):]
    tag = re.sub(r"[^A-Za-z0-9_-]", "_", prefix)
    text = _ID_RE.sub(lambda m: f"{m.group(1)}{tag}-{m.group(2)}", text)
    # glyphs are paths: keep the axis labels and legend entries readable for tests and
    # screen readers
    bars = [a for a in fig.get_axes() if hasattr(a, "_colorbar")]
    axes = [{"x": a.get_xlabel(), "y": a.get_ylabel(), "title": a.get_title(),
             "legend": [t.get_text() for t in a.get_legend().get_texts()]
             if a.get_legend() is not None else []}
            for a in fig.get_axes() if a not in bars]
    for leg in fig.legends:  # a figure legend (outside the axes) belongs to the first axes
        if axes:
            axes[0]["legend"] += [t.get_text() for t in leg.get_texts()]
    attr = html.escape(json.dumps(axes, ensure_ascii=False), quote=True)
    cbars = html.escape(json.dumps([b.get_ylabel() or b.get_xlabel() for b in bars],
                                   ensure_ascii=False), quote=True)
    label = html.escape("; ".join(f"{a['title']}: {a['y']} vs {a['x']}" for a in axes), quote=True)
    return text.replace("<svg", f'<svg data-axes="{attr}" data-colorbars="{cbars}" role="img" '
                        f'aria-label="{label}"', 1)


#: inches of one legend row below a figure, and of the axis label above it
LEGEND_ROW_IN = 0.15
XLABEL_IN = 0.5


def legend_below(fig: Figure, ax: Any, fontsize: float = 6.5, ncol: int = 1,
                 base_height: float = 3.0) -> dict[str, float]:
    """The axes' legend as a figure legend below the axes (outside the data), the figure
    made taller by its rows so the axes keep their size; returns the margins for
    :func:`to_svg`. No legend entries: the default margins."""
    handles, labels = ax.get_legend_handles_labels()
    if not labels:
        return DEFAULT_ADJUST
    rows = -(-len(labels) // ncol)
    legend_in = rows * LEGEND_ROW_IN + 0.1
    height = base_height + legend_in
    fig.set_size_inches(fig.get_figwidth(), height)
    fig.legend(handles, labels, loc="lower left", bbox_to_anchor=(0.09, 0.0), ncol=ncol,
               fontsize=fontsize, frameon=False)
    return {"left": 0.09, "right": 0.98, "bottom": (XLABEL_IN + legend_in) / height,
            "top": 1 - 0.3 / height}


def reduce_for_plot(x: np.ndarray, y: np.ndarray, n: int = MAX_PLOT_POINTS,
                    log: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """At most ~``n`` log (or linear) bins of an ASD, by mean power (level preserved)."""
    return reduce_mean_power(x, y, n, log)


def excerpt_svg(run: RunReport) -> str | None:
    """Time series excerpt (g vs s) with its torn reads marked (the samples the analysis
    flagged as read across an update: the repair replaces them)."""
    if run.excerpt is None:
        return None
    with _figure(f"excerpt-{run.run_id}", width=RUN_WIDTH, height=2.4) as fig:
        ax = fig.add_subplot()
        ax.plot(run.excerpt.x, run.excerpt.y, lw=0.6, drawstyle="steps-post",
                label="samples as read")
        if run.excerpt_torn_s:
            x = np.asarray(run.excerpt.x, dtype=float)
            k = np.searchsorted(x, np.asarray(run.excerpt_torn_s), side="left").clip(0, x.size - 1)
            ax.plot(x[k], np.asarray(run.excerpt.y, dtype=float)[k], "x", ms=4, color="C3",
                    label=f"torn reads ({len(k)} in the excerpt)")
        ax.set_xlabel("time [s]")
        ax.set_ylabel(f"{run.settings.get('axis', '')} acceleration [g]")
        ax.set_title(f"run {run.run_id}: time-series excerpt")
        if not run.excerpt_torn_s:
            return to_svg(fig, fig.get_label())
        # the legend below the axes (outside the data), the figure taller by its row
        return to_svg(fig, fig.get_label(), adjust=legend_below(fig, ax, ncol=2, base_height=2.4))


def _curve(run: RunReport, name: str, *cols: str) -> list[np.ndarray] | None:
    """Columns of a full-resolution curve of the run (None when it was not kept)."""
    c = run.curves.get(name)
    if c is None or any(col not in c.columns for col in cols):
        return None
    return [np.asarray(c.columns[col], dtype=float) for col in cols]


def psd_svg(run: RunReport) -> str | None:
    """ASD on log axes (mean-power log bins) with the detected lines and the noise density."""
    full = _curve(run, "psd", "f_hz", "asd_ug_rthz")
    if full is None and run.psd is None:
        return None
    f, a = full if full is not None else (run.psd.x, run.psd.y)
    keep = f > 0
    fx, ay = reduce_for_plot(f[keep], a[keep])
    with _figure(f"psd-{run.run_id}", width=RUN_WIDTH) as fig:
        ax = fig.add_subplot()
        ax.loglog(fx, ay, lw=0.7, label="ASD (log bins, mean power)")
        if run.peaks_hz:
            pk = np.asarray(run.peaks_hz)
            amp = np.interp(pk, f, a)
            ax.plot(pk, amp, "v", ms=4, color="C3", label=f"detected lines ({pk.size})")
        nd = run.metrics.get("noise_density")
        if nd:
            lo, hi = run.error_bar("noise_density")
            band = f" ({nd - lo:.4g}…{nd + hi:.4g})" if lo or hi else ""
            ax.axhline(nd, color="0.4", ls=":", lw=0.8,
                       label=f"noise density {nd:.4g}{band} µg/√Hz")
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel("ASD [µg/√Hz]")
        ax.set_title(f"run {run.run_id}: amplitude spectral density")
        return to_svg(fig, fig.get_label(), adjust=legend_below(fig, ax, ncol=2))


COMB_PANEL_MULTIPLES = 10.5


def comb_svg(run: RunReport) -> str | None:
    """The ASD on a *linear* frequency axis over the first ~10 multiples of the comb spacing
    (measured, else the expected read-synchronous spacing, else the beat), where an evenly
    spaced comb is visible as such."""
    full = _curve(run, "psd", "f_hz", "asd_ug_rthz")
    if full is None:
        return None
    f, a = full
    measured = run.metrics.get("peak_spacing")
    expected = run.metrics.get("expected_peak_spacing")
    spacing = measured or expected or run.metrics.get("beat") or run.metrics.get("predicted_beat")
    if not spacing or spacing <= 0:
        return None
    top = min(COMB_PANEL_MULTIPLES * spacing, float(f[-1]))
    sel = (f > 0) & (f <= top)
    if np.count_nonzero(sel) < 8:
        return None
    fx, ay = reduce_for_plot(f[sel], a[sel], MAX_PLOT_POINTS, log=False)
    with _figure(f"comb-{run.run_id}", width=RUN_WIDTH) as fig:
        ax = fig.add_subplot()
        ax.plot(fx, ay, lw=0.6, label="ASD (linear bins, mean power)")
        ax.set_yscale("log")
        ks = np.arange(1, int(top / spacing) + 1) * spacing
        what = ("comb spacing" if measured else
                "expected read-synchronous spacing (no comb found)" if expected else
                "beat (no comb found)")
        ax.plot(ks, np.full(ks.size, float(np.max(ay))) * 1.3, "|", ms=8, color="C2",
                label=f"k × {what} {spacing:.4g} Hz")
        if run.peaks_hz:
            pk = np.asarray([p for p in run.peaks_hz if p <= top])
            if pk.size:
                ax.plot(pk, np.interp(pk, f, a), "v", ms=3, color="C3", label="detected lines")
        ax.set_xlim(0, top)
        ax.set_xlabel("frequency [Hz] (linear)")
        ax.set_ylabel("ASD [µg/√Hz]")
        ax.set_title(f"run {run.run_id}: ASD over the first comb multiples")
        return to_svg(fig, fig.get_label(), adjust=legend_below(fig, ax, ncol=2))


def torn_svg(run: RunReport) -> str | None:
    """Spectrum of the torn-event train (0/1 per frame), when it was computed."""
    full = _curve(run, "torn_psd", "f_hz", "psd_per_hz")
    if full is None:
        return None
    f, p = full
    keep = f > 0
    fx, py = reduce_for_plot(f[keep], np.sqrt(p[keep]), MAX_PLOT_POINTS, log=False)
    with _figure(f"torn-{run.run_id}", width=RUN_WIDTH) as fig:
        ax = fig.add_subplot()
        ax.plot(fx, py ** 2, lw=0.6, label="torn-event spectrum (linear bins, mean power)")
        ax.set_yscale("log")
        beat = run.metrics.get("beat")
        if beat:
            ax.axvline(beat, color="C2", ls="--", lw=0.7, label=f"measured beat {beat:.4g} Hz")
        ax.set_xlabel("frequency [Hz] (linear)")
        ax.set_ylabel("PSD of torn events [1/Hz]")
        ax.set_title(f"run {run.run_id}: torn-event spectrum "
                     f"({run.metrics.get('torn_reads', 0)} torn reads)")
        return to_svg(fig, fig.get_label(), adjust=legend_below(fig, ax, ncol=2))


#: legend text of an IEEE 952 fit whose model does not describe the data
INADEQUATE = "model does not describe the data"


def fit_label(run: RunReport, attrs: dict[str, Any]) -> tuple[str, bool]:
    """Legend text of the run's IEEE 952 fit (supported terms with their 1σ interval, the
    others' upper bounds as ``B ≤ 378 µg``, χ²/dof) and whether the model describes the data
    (attribute ``model_adequate``, else the metric)."""
    adequate = attrs.get("model_adequate")
    if adequate is None:
        adequate = run.metrics.get("fit_model_adequate") != 0
    terms = [f"{t.name}={t.value:.3g} ({t.low:.3g}…{t.high:.3g}) {t.unit}"
             if t.low is not None and t.high is not None else f"{t.name}={t.value:.3g} {t.unit}"
             for t in run.fit_terms if t.value is not None]
    terms += [f"{t.name} ≤ {t.upper_bound:.3g} {t.unit}" for t in run.fit_terms
              if t.value is None and t.upper_bound is not None]  # not supported: its bound
    text = "IEEE 952 fit" + (": " + ", ".join(terms) if terms else "")
    chi = attrs.get("chi2_per_dof")
    if chi is not None:
        text += f"; χ²/dof {chi:.3g}"
    if not adequate:
        text = f"{text} — {INADEQUATE}"
    return text, bool(adequate)


def adev_svg(run: RunReport) -> str | None:
    """Allan deviation with CIs; each fit drawn only over its fit range, excluded τ shaded; an
    IEEE 952 fit whose model does not describe the data dotted in grey, its legend says so."""
    if run.adev is None or run.adev.x.size == 0:
        return None
    s = run.adev
    with _figure(f"adev-{run.run_id}", width=RUN_WIDTH) as fig:
        ax = fig.add_subplot()
        if s.lo is not None and s.hi is not None:
            ax.fill_between(s.x, s.lo, s.hi, alpha=0.25, color="C0", label="confidence interval")
        ax.loglog(s.x, s.y, "o-", ms=2.5, lw=0.8, label="Allan deviation")
        ranges = []
        for i, name in enumerate(("fit_ieee952", "fit_bench")):
            cols = _curve(run, name, "tau_s", "adev_g")
            if cols is None or cols[0].size == 0:
                continue
            tau, dev = cols
            attrs = run.curves[name].attrs
            style, color = "--", f"C{3 + i}"
            if name == "fit_ieee952":
                text, adequate = fit_label(run, attrs)
                if not adequate:
                    style, color = ":", "0.45"
            else:
                text = "bench model a1…a5"
                if "rms_residual_g" in attrs:
                    text += f": rms residual {attrs['rms_residual_g'] * 1e6:.3g} µg"
            ok = np.isfinite(dev) & (dev > 0)
            ax.loglog(tau[ok], dev[ok] * 1e6, style, color=color, lw=1.1 if style == ":" else 0.9,
                      label=text)
            ranges.append((float(attrs.get("tau_min_s", tau.min())),
                           float(attrs.get("tau_max_s", tau.max()))))
        if ranges:
            lo, hi = min(r[0] for r in ranges), max(r[1] for r in ranges)
            first = True
            for a, b in ((s.x.min() * 0.9, lo), (hi, s.x.max() * 1.1)):
                if b > a * 1.0001:
                    ax.axvspan(a, b, color="0.85", alpha=0.6, lw=0,
                               label="τ excluded from the fits" if first else None)
                    first = False
        ax.set_xlabel("τ [s]")
        ax.set_ylabel("σ(τ) [µg]")
        ax.set_title(f"run {run.run_id}: Allan deviation")
        return to_svg(fig, fig.get_label(), adjust=legend_below(fig, ax))


def run_svgs(run: RunReport) -> dict[str, str]:
    """The per-run plots (kind -> SVG text); kinds without data are left out."""
    out = {"excerpt": excerpt_svg(run), "psd": psd_svg(run), "comb": comb_svg(run),
           "torn": torn_svg(run), "adev": adev_svg(run)}
    return {k: v for k, v in out.items() if v}
