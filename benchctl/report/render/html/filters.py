"""report.html parts of the noise-reduction filters: the per-run before/after table and
figures, and the campaign table across runs (:mod:`benchctl.report.compute.filters_campaign`)."""

from __future__ import annotations

import html
from typing import Any

TERMS = ("N", "B", "K", "Q", "R")
#: ``basis`` of a term compared through the ADEV ratio (benchctl.analysis.filters.change)
RATIO_BASIS = "raw fit × ADEV ratio"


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


def _value_text(t: dict[str, Any] | None) -> str:
    """``v [lo, hi]`` or ``≤ bound`` (µg units), ``–`` when absent."""
    if not t:
        return "–"
    if t["supported"] and t["value"] is not None:
        ci = (f" [{t['low']:.3g}, {t['high']:.3g}]" if t["low"] is not None
              and t["high"] is not None else "")
        return f"{t['value']:.3g}{ci}"
    return f"≤ {t['upper_bound']:.3g}" if t.get("upper_bound") is not None else "–"


def ratio_text(t: dict[str, Any]) -> str:
    """``×r [lo, hi]``, ``×≤ hi`` or ``×≥ lo`` of a compared term ("" when unknown); an
    unbounded side is ``∞``."""
    r, lo, hi = t.get("ratio"), t.get("ratio_low"), t.get("ratio_high")
    top = "∞" if hi is None else f"{hi:.3g}"
    if r is not None:
        return f"×{r:.3g} [{_g(lo)}, {top}]"
    if hi is not None and not lo:
        return f"×≤ {hi:.3g}"
    if lo is not None:
        return f"×≥ {lo:.3g}"
    return ""


def _range(t: dict[str, Any]) -> str:
    lo, hi = t.get("tau_min_s"), t.get("tau_max_s")
    return "" if lo is None or hi is None else f"τ {lo:.3g}–{hi:.3g} s"


def term_text(t: dict[str, Any] | None) -> str:
    """A raw term: its value or bound. A term after a filter: ``before → after; ×ratio
    [interval] status`` (µg units), the τ range of the comparison for a term removed below
    the settled τ or compared through the ADEV ratio, and a caveat when the fits are not
    comparable. Plain text (the html table
    escapes it; ``benchctl analyze`` prints it)."""
    if not t:
        return "–"
    if "status" not in t:
        return _value_text(t)
    ratio = ratio_text(t)
    text = (f"{_value_text(t['before'])} → {_value_text(t)}; "
            + (f"{ratio} " if ratio else "") + t["status"])
    if t["status"] == "removed (bound)" and _range(t):
        text += f" at {_range(t)}"
    if t.get("basis") == RATIO_BASIS and _range(t):
        text += f" (after = raw × the filtered/raw ADEV ratio at {_range(t)})"
    if t.get("caveat"):
        text += f" ({t['caveat']})"
    return text


def _table(caption: str, css: str, head: list[str], body: list[list[str]]) -> str:
    rows = "".join("<tr>" + "".join(f'<td class="t">{_e(c)}</td>' for c in r) + "</tr>"
                   for r in body)
    return (f'<table class="{css}"><caption>{_e(caption)}</caption><thead><tr>'
            + "".join(f"<th>{_e(h)}</th>" for h in head) + f"</tr></thead><tbody>{rows}"
            "</tbody></table>")


def filters_html(rows: list[dict[str, Any]]) -> str:
    """Before/after table of one run's filters: density, N, B, K, Q, R (µg units, 1σ interval
    or upper bound; after a filter ``before → after``, the ratio with its interval and the
    status changed / unchanged / removed (bound) / not resolved), each filter's nominal delay
    and bandwidth, its measured −3 dB bandwidth, noise bandwidth and the τ from which its ADEV
    is unchanged, and the τ its output is fitted from (how it was found, under the table)."""
    names = [n for n in TERMS if any(n in r["terms"] for r in rows)]
    head = ["filter", "causal", "delay [s]", "−3 dB bandwidth [Hz]", "measured −3 dB [Hz]",
            "measured noise bandwidth [Hz]", "ADEV unchanged (±2 %) from τ [s]",
            "fitted from τ [s]", "noise density [µg/√Hz]",
            *[f"{n} [{next(r['terms'][n]['unit'] for r in rows if n in r['terms'])}]"
              for n in names], "power-law model adequate", "what it does"]
    body = []
    for k, r in enumerate(rows):
        nd, ratio = r["noise_density"], r["noise_density_ratio"]
        resp = r.get("response") or {}
        settled = r.get("settled_tau_s")
        body.append([r["label"], "yes" if r["causal"] else "no", _g(r["delay_s"]),
                     _g(r["bandwidth_hz"]), _g(resp.get("bandwidth_3db_hz")),
                     _g(resp.get("noise_bandwidth_hz")), _g(resp.get("tau_unchanged_s")),
                     _g(settled) if k == 0 or settled is not None else "nowhere",
                     f"{nd:.4g}" + ("" if ratio in (None, 1.0) else f" (×{ratio:.3g})"),
                     *[term_text(r["terms"].get(n)) for n in names],
                     {True: "yes", False: "NO", None: "–"}[r["model_adequate"]],
                     r["description"]])
    notes = "".join(f"<li>{_e(r['label'])}: {_e(r['settled'])}</li>" for r in rows[1:]
                    if r.get("settled"))
    return (_table("noise-reduction filters: every term before (raw) and after each filter, "
                   "same band; after a filter each term is fitted only where the filter has "
                   "settled and compared over the same τ (ratio after/before with its "
                   "interval, which holds whatever the two fits' correlation)", "filters",
                   head, body)
            + (f'<ul class="filters-settled">{notes}</ul>' if notes else ""))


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


def _campaign_term(t: dict[str, Any] | None, runs: int) -> str:
    """``verdict; ×median [min, max] (n=…); intervals within [lo, hi]; status counts``."""
    if t is None:
        return "–"
    hull = t["ratio_interval"]
    parts = [str(t["verdict"] or "–")]
    if t["ratio"]["n"]:
        parts.append(_ratio_text(t["ratio"]))
    if hull["low"] is not None or hull["high"] is not None:
        top = "∞" if hull["high"] is None else f"{hull['high']:.3g}"
        parts.append(f"intervals within [{_g(hull['low'])}, {top}]")
    counts = ", ".join(f"{s} {n}" for s, n in t["status"].items() if n)
    parts.append(f"{counts} of {runs}; supported before → after {t['supported_before']} → "
                 f"{t['supported_after']}")
    return "; ".join(parts)


def campaign_filters_html(table: list[dict[str, Any]]) -> str:
    """The campaign table across runs ("" without filters): per filter the noise-density
    ratio, the τ its outputs are fitted from and per term the campaign's verdict (the runs'
    common status, else mixed), the ratio after/before (median [min, max] over the runs where
    both sides have a value), the hull of the runs' ratio intervals, how many runs give each
    status and in how many runs it is supported before → after."""
    if not table:
        return ""
    names = [n for n in TERMS if any(n in e["terms"] for e in table)]
    head = ["filter", "runs", "noise density after/before", "measured −3 dB [Hz] (median)",
            "delay at DC [s] (median)", "fitted from τ [s] (median [min, max])",
            *[f"{n} after/before" for n in names]]
    body = []
    for e in table:
        st = e.get("settled_tau_s") or {}
        cells = [e["filter"], str(e["runs"]), _ratio_text(e["noise_density_ratio"]),
                 _g(e["response"]["bandwidth_3db_hz"]["median"]),
                 _g(e["response"]["delay_s"]["median"]),
                 "nowhere" if not st.get("n") else
                 f"{st['median']:.3g} [{st['min']:.3g}, {st['max']:.3g}] (n={st['n']})"]
        cells += [_campaign_term(e["terms"].get(n), e["runs"]) for n in names]
        body.append(cells)
    return ("<h3>Noise-reduction filters across runs</h3>\n"
            + _table("each term after/before per filter: verdict (changed: the ratio's "
                     "interval excludes 1; unchanged: it contains 1; removed (bound): what is "
                     "left is bounded below the raw term where the raw record shows it; not "
                     "resolved: the data do not tell; mixed: the runs differ), ratio median "
                     "[min, max] over the runs where both sides have a value, the hull of the "
                     "runs' ratio intervals, runs per status and runs where the term is "
                     "supported before (raw) → after (filtered)", "filters-campaign", head,
                     body))
