"""report.html parts saying what the page is: the simulated-bench banner, the variant line
and the provenance block (bench, firmware, capture, software, metadata, analysis settings).

The values come from :mod:`benchctl.report.compute.provenance` and
:func:`benchctl.report.tables.provenance_table` / :func:`benchctl.report.tables.settings_table`;
nothing is computed here.
"""

from __future__ import annotations

import contextlib
import html
import os
from pathlib import Path

from benchctl.report.model import CampaignReport
from benchctl.report.tables import Table, provenance_table, settings_table


def _e(text: object) -> str:
    return html.escape(str(text), quote=True)


def _text_table(table: Table, css_class: str) -> str:
    head = "".join(f"<th>{_e(c.title)}</th>" for c in table.columns)
    body = "".join("<tr>" + "".join(f'<td class="t">{_e(row.get(c.key, ""))}</td>'
                                    for c in table.columns) + "</tr>" for row in table.rows)
    return (f'<table class="{css_class}"><thead><tr>{head}</tr></thead>'
            f"<tbody>{body}</tbody></table>")


def banner_html(report: CampaignReport) -> str:
    """A banner at the top when some runs' data come from software (the ``sim://`` simulator,
    a software-in-the-loop or QEMU build), not from hardware; "" otherwise."""
    p = report.provenance
    n = int(p.get("not_hardware_runs", 0))
    if n == 0:
        return ""
    kinds = ", ".join(str(k["value"]) for k in p.get("kinds", [])
                      if k["value"] != "hardware")
    runs = f"all {n}" if n == int(p.get("runs", 0)) else f"{n} of {p.get('runs')}"
    benches = ", ".join(str(b["value"]) for b in p.get("benches", []))
    return (f'<p class="banner" data-simulated="yes" role="note"><b>Simulated bench</b>: the '
            f"data of {_e(runs)} runs come from software ({_e(kinds)}; bench {_e(benches)}), "
            "not from sensor hardware.</p>")


def variant_html(report: CampaignReport, out_dir: Path | None = None) -> str:
    """``This is variant <id> of the report of <run dir>: <options>`` with a link to the
    default report (relative to ``out_dir``, where this page is written); "" for the
    campaign's default report."""
    v = report.variant
    if not v:
        return ""
    parent = Path(v["parent_report"])
    href = parent.as_uri() if parent.is_absolute() else str(parent)
    if out_dir is not None:
        with contextlib.suppress(ValueError):  # another drive (Windows): keep the file URL
            href = os.path.relpath(parent, out_dir)
    return (f'<p class="variant" data-variant="{_e(v["id"])}">This page is variant '
            f"<code>{_e(v['id'])}</code> of the report of {_e(v['of'])}: "
            f"<code>{_e(v['text'])}</code>. The report of the campaign as run: "
            f'<a href="{_e(href)}">{_e(parent.name)}</a>.</p>')


def provenance_html(report: CampaignReport) -> str:
    """The provenance block: where the data came from, then the analysis settings used (a
    table: setting, value, where it came from)."""
    if not report.provenance:
        return ""
    table = settings_table(report)
    changed = [f"{r['setting']}={r['value']} ({r['from']})" for r in table.rows
               if r["from"] not in ("default", "")]
    summary = (f"Analysis settings: {len(table.rows)}, "
               + (f"not at their defaults: {'; '.join(changed)}" if changed
                  else "all at their defaults"))
    return ('<section class="provenance" id="provenance"><h2>Provenance</h2>\n'
            + _text_table(provenance_table(report), "provenance")
            + f'\n<details class="settings"><summary>{_e(summary)}</summary>\n'
            + _text_table(table, "settings") + "\n</details></section>")
