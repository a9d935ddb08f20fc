"""report.html: one self-contained page (inline CSS, inline SVG plots, no scripts or fonts).

The page opens offline: nothing is fetched, so it can be mailed or archived with the data.
"""

from __future__ import annotations

import html
import os
from pathlib import Path

from benchctl.report.metrics import unit_of
from benchctl.report.model import CampaignReport, RunReport
from benchctl.report.render.figures import run_figures
from benchctl.report.render.html.filters import (
    campaign_filters_html,
    filter_figures_html,
    filters_html,
)
from benchctl.report.render.html.provenance import banner_html, provenance_html, variant_html
from benchctl.report.render.plots import campaign as plots_campaign
from benchctl.report.render.plots import mismatch as plots_mismatch
from benchctl.report.render.plots import sweep
from benchctl.report.render.plots import waterfall as plots_waterfall
from benchctl.report.tables import (
    LEGEND,
    Measured,
    Table,
    cell_text,
    expectations_table,
    failures_table,
    key_summary_table,
    run_metrics_table,
    selection_text,
    summary_table,
)

CSS = """
body{font-family:sans-serif;margin:1.5em;color:#222;max-width:1200px}
h1{font-size:1.5em}h2{font-size:1.25em;border-bottom:1px solid #ccc;margin-top:2em}
h3{font-size:1.05em}
table{border-collapse:collapse;font-size:0.8em;margin:0.5em 0}
details.full{overflow-x:auto;max-width:100%}
th,td{border:1px solid #ccc;padding:2px 6px;text-align:right;white-space:nowrap}
th{background:#f0f0f0}td.t{text-align:left}
.bad{color:#a00}.ok{color:#060}.err{white-space:pre-wrap;text-align:left}
figure{margin:0.5em 0}figure svg{max-width:100%;height:auto}
.meta{font-size:0.85em;color:#555}
.warn{color:#a00;font-weight:bold}p.warn{border-left:4px solid #a00;padding-left:0.5em}
tr.caveat td{background:#fff3f3}td.wrap{white-space:normal;min-width:16em}
section.run{border-left:3px solid #ddd;padding-left:1em;margin:1em 0}
p.banner{background:#fff4d6;border:2px solid #c80;padding:0.5em 1em}
p.variant{background:#eef4ff;border-left:4px solid #36c;padding:0.3em 0.6em}
table.provenance td,table.settings td{white-space:normal;word-break:break-word}
table.provenance th,table.settings th{text-align:left}details.settings{margin:0.5em 0}
"""


def _e(text: object) -> str:
    return html.escape(str(text), quote=True)


def table_html(table: Table, css_class: str) -> str:
    """An HTML table; text columns are left-aligned."""
    head = "".join(f"<th>{_e(c.title)}</th>" for c in table.columns)
    body = []
    for row in table.rows:
        cells = []
        for c in table.columns:
            v = row.get(c.key)
            text = cell_text(c, v)
            numeric = isinstance(v, int | float | Measured) and not isinstance(v, bool)
            cls = "" if numeric else "t"
            if c.key == "error":
                cls = "err"
            elif c.key in ("meaning", "uncertainty"):
                cls = "t wrap"
            cells.append(f'<td class="{cls}">{_e(text)}</td>' if cls else f"<td>{_e(text)}</td>")
        tr = '<tr class="caveat">' if row.get("caveat") else "<tr>"
        body.append(tr + "".join(cells) + "</tr>")
    return (f'<table class="{css_class}"><thead><tr>{head}</tr></thead>'
            f"<tbody>{''.join(body)}</tbody></table>")


def _figure(svg: str | None, caption: str, kind: str) -> str:
    if not svg:
        return ""
    return (f'<figure class="plot" data-plot="{kind}">{svg}'
            f"<figcaption>{_e(caption)}</figcaption></figure>")


def run_section(run: RunReport) -> str:
    """One run: identity, raw-data check, metrics table and its three plots."""
    s = run.settings
    title = (f"Run {run.index} · {run.run_id} · ODR {s.get('odr_hz', '?')} Hz · "
             f"{s.get('usart_baud', '?')} baud · axis {s.get('axis', '?')}")
    parts = [f'<section class="run" id="run-{_e(run.run_id)}"><h3>{_e(title)}</h3>',
             f'<p class="meta">file: {_e(os.path.basename(run.path))} · status: {_e(run.status)}'
             f" · {_e(run.raw_check)}</p>"]
    parts += adequacy_html(run)
    parts.append(table_html(run_metrics_table(run), "metrics"))
    if run.notes:
        items = "".join(f'<li id="{_e(run.run_id)}-note-{k}">{_e(n)}</li>'
                        for k, n in enumerate(run.notes, 1))
        parts.append(f'<ol class="notes meta">{items}</ol>')
    if run.peaks_hz:
        shown = ", ".join(f"{p:.4g}" for p in run.peaks_hz[:30])
        more = f" … ({len(run.peaks_hz)} total)" if len(run.peaks_hz) > 30 else ""
        parts.append(f'<p class="meta">detected peaks [Hz]: {_e(shown)}{_e(more)}</p>')
    if run.filters:
        parts.append(filters_html(run.filters))
    svgs = run.svgs or run_figures(run)
    parts.append(_figure(svgs.get("excerpt"), "time-series excerpt", "excerpt"))
    parts.append(_figure(svgs.get("psd"), "ASD (log axes) with detected lines", "psd"))
    parts.append(_figure(svgs.get("comb"), "ASD on a linear frequency axis over the first comb "
                         "multiples", "comb"))
    parts.append(_figure(svgs.get("torn"), "spectrum of the torn-event train", "torn"))
    parts.append(_figure(svgs.get("adev"), "Allan deviation with CIs; fits over their fit range",
                         "adev"))
    if run.filters:
        parts.append(filter_figures_html(run.filters, svgs))
    parts.append("</section>")
    return "\n".join(parts)


def adequacy_html(run: RunReport) -> list[str]:
    """A warning line for each fit whose model does not describe the data (the record's and
    the raw record's), above the numbers it qualifies."""
    out = []
    for suffix, what in (("", ""), ("_raw", " of the raw record (torn spikes kept)")):
        if run.metrics.get(f"fit_model_adequate{suffix}") == 0:
            chi = run.metrics.get(f"fit_chi2_per_dof{suffix}")
            chi_text = "" if chi is None else f" (χ²/dof {float(chi):.3g})"
            out.append(f'<p class="warn" data-adequate="no">IEEE 952 fit{_e(what)}: the model '
                       f"does not describe the data{_e(chi_text)}: its terms are shown with "
                       "the systematic error the fit had to add; see the notes</p>")
    return out


def notes_html(report: CampaignReport) -> str:
    """The campaign's notes (provenance, notes every run had), "" when none."""
    if not report.notes:
        return ""
    items = "".join(f"<li>{_e(n)}</li>" for n in report.notes)
    return f'<h3>Campaign notes</h3>\n<ul class="campaign-notes">{items}</ul>\n'


def campaign_section(report: CampaignReport) -> str:
    """Campaign-level plots: rate vs ODR, comb spacing vs baud with its residual panel, the
    waterfall, the ADEV and ASD overlays, noise vs swept parameters, the mismatch figure."""
    good = report.good_runs
    figs = [
        _figure(sweep.rate_vs_odr_svg(good), "effective update rate vs configured ODR", "rate"),
        _figure(sweep.peaks_vs_baud_svg(report.comb_sweep),
                "comb spacing vs achieved baud; below: measured / predicted per run (log axes)",
                "beat"),
    ]
    if report.comb_sweep is not None and report.comb_sweep.notes and figs[-1]:
        figs.append('<ul class="comb-notes meta">'
                    + "".join(f"<li>{_e(n)}</li>" for n in report.comb_sweep.notes) + "</ul>")
    figs.append(waterfall_html(report))
    params = sweep.swept_parameters(good)
    figs.append(_figure(plots_campaign.overlay_adev_svg(good, params),
                        "Allan deviation of every run with its confidence interval (band); "
                        "colour: the swept setting (colour bar)", "overlay-adev"))
    figs.append(_figure(plots_campaign.overlay_asd_svg(good, params),
                        "ASD of every run; colour: the swept setting (colour bar)", "overlay-asd"))
    for p in params:
        figs.append(_figure(plots_campaign.noise_vs_param_svg(good, p, unit_of),
                            f"noise terms vs {p}", f"noise-{p}"))
    figs.append(mismatch_html(report))
    verdict = report.mechanism
    line = "" if verdict is None else (
        f'<p class="verdict" data-verdict="{_e(verdict.verdict)}"><b>Comb mechanism: '
        f"{_e(verdict.verdict)}</b> — {_e('; '.join(verdict.reasons))}</p>")
    body = "\n".join(f for f in figs if f)
    filters = campaign_filters_html(report.filters_campaign)
    return (f"<h2>Campaign</h2>\n{notes_html(report)}{line}\n{expectations_html(report)}"
            f"{filters}{body}")


def waterfall_html(report: CampaignReport) -> str:
    """The waterfall of the runs' ASDs with its notes ("" with fewer than 3 runs with an ASD)."""
    data = report.waterfall
    svg = plots_waterfall.waterfall_svg(data)
    if data is None or not svg:
        return ""
    notes = "".join(f"<li>{_e(n)}</li>" for n in data.notes)
    return (_figure(svg, "ASD of every run (colour, dB re 1 µg/√Hz) against "
                    f"{data.param or 'run index'} and frequency, with each run's predicted "
                    "comb teeth (▽)", "waterfall")
            + f'<ul class="waterfall-notes meta">{notes}</ul>')


def mismatch_html(report: CampaignReport) -> str:
    """The read/update mismatch figure with its truth and notes ("" when the campaign does not
    span the ratio)."""
    data = report.mismatch
    svg = plots_mismatch.mismatch_svg(data)
    if data is None or not svg:
        return ""
    notes = "".join(f"<li>{_e(n)}</li>" for n in data.notes)
    return (_figure(svg, "k′/k against f_r/f_u: as-sampled and referred to the sensor, over "
                    f"the truth ({data.truth}); lines: the mismatch law (fit with N and K)",
                    "mismatch") + (f'<ul class="mismatch-notes meta">{notes}</ul>' if notes
                                   else ""))


def expectations_html(report: CampaignReport) -> str:
    """The campaign's ``expect:`` judged per run: measured vs expected ("" when none)."""
    if not report.expectations:
        return ""
    bad = sum(not e.ok for e in report.expectations)
    verdict = (f'<span class="bad">{bad} of {len(report.expectations)} not met</span>' if bad
               else f'<span class="ok">all {len(report.expectations)} met</span>')
    table = table_html(expectations_table(report), "expectations")
    table = table.replace("<td>FAIL</td>", '<td class="bad">FAIL</td>')
    table = table.replace('<td class="t">FAIL</td>', '<td class="t bad">FAIL</td>')
    return f"<h3>Expected values: {verdict}</h3>\n{table}\n"


def _selection_line(report: CampaignReport) -> str:
    """``<br>selection: --only 3,5: 2 of 9 runs`` for a report of some runs (else empty)."""
    sel = report.selection
    if not sel:
        return ""
    return "<br>selection: " + _e(selection_text(sel, sel["runs"], sel["of"]))


def render(report: CampaignReport, out_dir: Path | None = None) -> str:
    """The whole page as text; ``out_dir``: where it is written (a variant's link to the
    default report is relative to it)."""
    bad = report.bad_runs
    versions = ", ".join(f"{k} {v}" for k, v in sorted(report.versions.items()))
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>benchctl report: {_e(report.campaign_name)}</title>",
        f"<style>{CSS}</style></head><body>",
        f"<h1>benchctl report: {_e(report.campaign_name)}</h1>",
        banner_html(report),
        variant_html(report, out_dir),
        f'<p class="meta">results: {_e(report.results_dir)} · generated {_e(report.generated_utc)}'
        f" · {len(report.runs)} runs ({len(report.good_runs)} analysed, {len(bad)} failed)"
        f"{_selection_line(report)}"
        f"<br>versions: {_e(versions)}<br>analysis settings: the table under "
        '<a href="#provenance">Provenance</a></p>',
        "<h2>Summary</h2>",
        table_html(key_summary_table(report), "summary"),
        f'<p class="meta">uncertainties: {_e(LEGEND)}</p>',
        '<details class="full"><summary>all settings and metrics (full table)</summary>',
        table_html(summary_table(report), "summary-full"),
        "</details>",
    ]
    if bad:
        parts += ['<h2 class="bad">Failed, aborted and unreadable runs</h2>',
                  table_html(failures_table(report), "failures")]
    parts.append(provenance_html(report))
    parts.append(campaign_section(report))
    parts.append("<h2>Runs</h2>")
    parts += [run_section(r) for r in report.good_runs]
    parts.append("</body></html>")
    return "\n".join(p for p in parts if p)


def write_html(report: CampaignReport, path: Path) -> Path:
    """Write report.html atomically (unique temp file, fsync, os.replace, dir fsync)."""
    from benchctl.report.files import atomic_write_text

    return atomic_write_text(path, render(report, path.parent))
