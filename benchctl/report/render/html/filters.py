"""report.html parts of the noise-reduction filters: the per-run before/after table and
figures, and the campaign table across runs (:mod:`benchctl.report.compute.filters_campaign`)."""

from __future__ import annotations

import html
from typing import Any

TERMS = ("N", "B", "K", "Q", "R")


def _e(text: object) -> str:
    return html.escape(str(text), quote=True)


def _g(v: Any, digits: int = 3) -> str:
    return "–" if v is None else f"{v:.{digits}g}"


def figure(svg: str | None, caption: str, kind: str) -> str:
    """``<figure data-plot=kind>`` around an inline SVG ("" without one)."""
    if not svg:
        return ""
    return (f'<figure class="plot" data-plot="{_e(kind)}">{svg}'
            f"<figcaption>{_e(caption)}</figcaption></figure>")


def _term_text(t: dict[str, Any] | None) -> str:
    """``v [lo, hi] (×ratio)`` or ``≤ bound`` (µg units), ``–`` when absent."""
    if not t:
        return "–"
    if t["supported"] and t["value"] is not None:
        ci = (f" [{t['low']:.3g}, {t['high']:.3g}]" if t["low"] is not None
              and t["high"] is not None else "")
        ratio = f" (×{t['ratio']:.3g})" if t.get("ratio") is not None else ""
        return f"{t['value']:.3g}{ci}{ratio}"
    return f"≤ {t['upper_bound']:.3g}" if t.get("upper_bound") is not None else "–"


def _table(caption: str, css: str, head: list[str], body: list[list[str]]) -> str:
    rows = "".join("<tr>" + "".join(f'<td class="t">{_e(c)}</td>' for c in r) + "</tr>"
                   for r in body)
    return (f'<table class="{css}"><caption>{_e(caption)}</caption><thead><tr>'
            + "".join(f"<th>{_e(h)}</th>" for h in head) + f"</tr></thead><tbody>{rows}"
            "</tbody></table>")


def filters_html(rows: list[dict[str, Any]]) -> str:
    """Before/after table of one run's filters: density, N, B, K, Q, R (µg units, 1σ interval
    or upper bound, ratio filtered/raw), each filter's nominal delay and bandwidth, and its
    measured −3 dB bandwidth, noise bandwidth and the τ from which its ADEV is unchanged."""
    names = [n for n in TERMS if any(n in r["terms"] for r in rows)]
    head = ["filter", "causal", "delay [s]", "−3 dB bandwidth [Hz]", "measured −3 dB [Hz]",
            "measured noise bandwidth [Hz]", "ADEV unchanged (±2 %) from τ [s]",
            "noise density [µg/√Hz]",
            *[f"{n} [{next(r['terms'][n]['unit'] for r in rows if n in r['terms'])}]"
              for n in names], "power-law model adequate", "what it does"]
    body = []
    for r in rows:
        nd, ratio = r["noise_density"], r["noise_density_ratio"]
        resp = r.get("response") or {}
        body.append([r["label"], "yes" if r["causal"] else "no", _g(r["delay_s"]),
                     _g(r["bandwidth_hz"]), _g(resp.get("bandwidth_3db_hz")),
                     _g(resp.get("noise_bandwidth_hz")), _g(resp.get("tau_unchanged_s")),
                     f"{nd:.4g}" + ("" if ratio in (None, 1.0) else f" (×{ratio:.3g})"),
                     *[_term_text(r["terms"].get(n)) for n in names],
                     {True: "yes", False: "NO", None: "–"}[r["model_adequate"]],
                     r["description"]])
    return _table("noise-reduction filters: every term before (raw) and after each filter, "
                  "same band and τ range", "filters", head, body)


def filter_figures_html(rows: list[dict[str, Any]], svgs: dict[str, str]) -> str:
    """The run's filter figures: ADEV and ASD overlays, then each filter's response."""
    parts = [
        figure(svgs.get("filter-adev"), "Allan deviation, raw vs each filter (CIs shaded; each "
               "IEEE 952 fit drawn over its fit τ range only)", "filter-adev"),
        figure(svgs.get("filter-asd"), "ASD, raw vs each filter (log bins, mean power)",
               "filter-asd"),
    ]
    for i, row in enumerate(rows[1:]):
        resp = row.get("response") or {}
        cap = (f"{row['label']}: measured step response, gain and group delay "
               f"(−3 dB {_g(resp.get('bandwidth_3db_hz'))} Hz, noise bandwidth "
               f"{_g(resp.get('noise_bandwidth_hz'))} Hz, delay at DC {_g(resp.get('delay_s'))} "
               f"s; {resp.get('method', 'not measured')})")
        parts.append(figure(svgs.get(f"filter-response-{i}"), cap, f"filter-response-{i}"))
    return "\n".join(p for p in parts if p)


def _ratio_text(s: dict[str, Any]) -> str:
    if not s.get("n"):
        return "–"
    return f"×{s['median']:.3g} [{s['min']:.3g}, {s['max']:.3g}] (n={s['n']})"


def campaign_filters_html(table: list[dict[str, Any]]) -> str:
    """The campaign table across runs ("" without filters): per filter the noise-density
    ratio and each term's ratio after/before (median [min, max] over the runs where the term
    is supported before and after) and in how many runs it is supported before → after."""
    if not table:
        return ""
    names = [n for n in TERMS if any(n in e["terms"] for e in table)]
    head = ["filter", "runs", "noise density after/before", "measured −3 dB [Hz] (median)",
            "delay at DC [s] (median)",
            *[f"{n} after/before; supported before → after" for n in names]]
    body = []
    for e in table:
        cells = [e["filter"], str(e["runs"]), _ratio_text(e["noise_density_ratio"]),
                 _g(e["response"]["bandwidth_3db_hz"]["median"]),
                 _g(e["response"]["delay_s"]["median"])]
        for n in names:
            t = e["terms"].get(n)
            cells.append("–" if t is None else
                         f"{_ratio_text(t['ratio'])}; {t['supported_before']} → "
                         f"{t['supported_after']} of {e['runs']}")
        body.append(cells)
    return ("<h3>Noise-reduction filters across runs</h3>\n"
            + _table("ratio after/before of each term, median [min, max] over the runs where "
                     "it is supported both before and after; runs where it is supported before "
                     "(raw) → after (filtered)", "filters-campaign", head, body))
