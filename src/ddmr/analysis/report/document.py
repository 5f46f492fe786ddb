"""The report as one self-contained HTML document: the claims, the scenario and metrics
tables, the plots (plotly.js embedded: no network needed)."""

from __future__ import annotations

import html
import json
import math
import re
from pathlib import Path

from ... import __version__
from ...sim.metric_defs import METRIC_UNITS, METRICS
from ..results import Results
from .plotting import color, diverged_text, figures
from .scenarios import scenario_rows


#: (metrics.json key, row label, better) of the report's table, from the metrics' declarations:
#: "min" marks the smallest value as best; None marks nothing.
METRIC_ROWS = [(m.key, m.label, m.better) for m in METRICS if m.label]


def best_columns(values, better: str | None) -> set[int]:
    """Indices of the best value(s) of one metrics row.

    ``better="min"``: the smallest finite value; ``None`` (no direction): nothing. Nothing
    is marked either when fewer than two runs have a value or when all values are equal.

    >>> sorted(best_columns([0.3, 0.1, None, 0.1], "min"))
    [1, 3]
    >>> best_columns([0.3, 0.1], None), best_columns([0.2, 0.2], "min"), best_columns([0.2, None], "min")
    (set(), set(), set())
    """
    finite = [(i, v) for i, v in enumerate(values) if v is not None and math.isfinite(v)]
    if better is None or len(finite) < 2 or len({v for _, v in finite}) == 1:
        return set()
    if better != "min":
        raise ValueError(f"`better` must be 'min' or None, got {better!r}.")
    best = min(v for _, v in finite)
    return {i for i, v in finite if v == best}


# ---------------------------------------------------------------- HTML

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0;color:#222;background:#fafafa}
main{max-width:1280px;margin:0 auto;padding:18px 28px 40px}
h1{font-size:1.55em;margin:.2em 0}h2{font-size:1.2em;margin:1.6em 0 .5em;border-bottom:1px solid #ddd;padding-bottom:.2em}
p.meta{color:#666;font-size:.85em}
table{border-collapse:collapse;font-size:.86em;background:#fff;margin:.4em 0}
th,td{border:1px solid #ddd;padding:4px 8px;vertical-align:top;text-align:left}
th{background:#f0f0f0}td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
td.best{background:#dff3df;font-weight:600}td.best::after{content:" ★";color:#2a7a2a}
tr.differs th{border-left:4px solid #e08a00}
.holds{color:#17692e;font-weight:700;white-space:nowrap}.fails{color:#b3261e;font-weight:700;white-space:nowrap}
.swatch{display:inline-block;width:.9em;height:.9em;border-radius:2px;margin-right:.35em;vertical-align:-.1em}
.plot{background:#fff;border:1px solid #e3e3e3;margin:10px 0 4px;min-height:300px}
.note{color:#8a5a00;font-size:.85em}ul.assume{font-size:.86em;color:#444}ul.warnings{color:#8a5a00}
"""


def escape_html(text) -> str:
    return html.escape(str(text), quote=True)


def _fmt_metric(v) -> str:
    if v is None:
        return "–"
    return f"{v:.4g}"


def _claims_html(claims) -> str:
    rows = "".join(
        f"<tr><td>{escape_html(c['claim'])}</td><td>{escape_html(c['evidence'])}</td>"
        f"<td class='{'holds' if c['holds'] else 'fails'}'>{'✔ holds' if c['holds'] else '✘ does not hold'}</td></tr>"
        for c in claims)
    return ("<table id='claims'><tr><th>the paper's claim</th><th>what the runs show</th><th>verdict</th></tr>"
            f"{rows}</table>")


def _header_row(runs) -> str:
    return "<tr><th></th>" + "".join(
        f"<th><span class='swatch' style='background:{color(i)}'></span>{escape_html(r.label)}</th>"
        for i, r in enumerate(runs)) + "</tr>"


def _scenario_html(runs) -> str:
    body = ""
    for label, cells in scenario_rows(runs):
        if len(set(cells)) > 1:
            body += (f"<tr class=differs><th>{escape_html(label)}</th>"
                     + "".join(f"<td>{escape_html(c)}</td>" for c in cells) + "</tr>")
        else:           # the same for every run: one cell across
            body += f"<tr><th>{escape_html(label)}</th><td colspan={len(cells)}>{escape_html(cells[0])}</td></tr>"
    return f"<table id='scenarios'>{_header_row(runs)}{body}</table>"


def _metrics_html(runs) -> str:
    body = ""
    for key, label, better in METRIC_ROWS:
        values = [r.metrics.get(key) for r in runs]
        if all(v is None for v in values) and key != "capture_time_s":
            continue
        best = best_columns(values, better)
        unit = METRIC_UNITS.get(key, "")
        body += (f"<tr data-metric='{key}'><th>{escape_html(label)} [{escape_html(unit)}]"
                 f"{'' if better else ' <small>(no better direction)</small>'}</th>"
                 + "".join(f"<td class='num{' best' if i in best else ''}'>{_fmt_metric(v)}</td>"
                           for i, v in enumerate(values)) + "</tr>")
    return f"<table id='metrics'>{_header_row(runs)}{body}</table>"


def _json_for_script(obj: str) -> str:
    return obj.replace("</", "<\\/")     # a JSON string may not close the <script> element


def build_report(results: Results, *, title: str | None = None) -> str:
    """The report of ``results`` as one HTML document (str)."""
    runs = list(results.runs)
    title = title or ("Reproduction of Yiğit & Sezgin (2023): KBBC + PID vs KBBC + SMC" if results.claims
                      else "Comparison of " + " vs ".join(r.label for r in runs))
    parts = [f"<h1>{escape_html(title)}</h1>",
             f"<p class='meta'>ddmr {escape_html(__version__)} · {len(runs)} run(s) from "
             f"{escape_html(', '.join(results.sources))} · plots: drag to zoom, double-click to reset, "
             "click a legend entry to hide it</p>"]
    if results.claims:
        st = results.study or {}
        setting = st.get("setting", {})
        parts += ["<h2>The paper's claims</h2>",
                  f"<p>Gain set <b>{escape_html(st.get('gains', '?'))}</b>, {escape_html(setting.get('label', ''))}"
                  f"{(' (' + escape_html(setting['why']) + ')') if setting.get('why') else ''}.</p>",
                  _claims_html(results.claims)]
        if st.get("assumptions"):
            parts.append("<p>Assumptions (the paper leaves these open):</p><ul class='assume'>"
                         + "".join(f"<li>{escape_html(a)}</li>" for a in st["assumptions"]) + "</ul>")
    warned = [(r, w) for r in runs for w in (r.meta.get("warnings") or [])]
    if warned:
        parts.append("<h2>Warnings</h2><ul class='warnings'>"
                     + "".join(f"<li><b>{escape_html(r.label)}</b>: {escape_html(w)}</li>" for r, w in warned) + "</ul>")
    parts += ["<h2>Scenarios</h2><p class='meta'>rows marked orange on the left differ between the runs; "
              "a row the runs share is one cell across</p>",
              _scenario_html(runs),
              "<h2>Metrics</h2><p class='meta'>★ best value of the row (smallest); rows with no better "
              "direction are not marked; – : none (never captured, or no electrical energy for ideal drives)</p>",
              _metrics_html(runs), "<h2>Plots</h2><p class='meta'>Runs that coincide (a nominal and a "
              "payload run before the payload lands) hide one another: click a legend entry to hide a run. "
              "Dotted verticals: payload landings and other events.</p>"]
    parts += [f"<p class='note diverged'>{escape_html(diverged_text(r))}: drawn up to its last sample before "
              f"the divergence; the diverged state: {escape_html(r.meta.get('reason') or '?')}</p>"
              for r in runs if r.diverged_at_s is not None]
    specs = []
    for fid, fig, missing in figures(runs):
        specs.append(fid)
        parts.append(plot_block(fid, fig))
        if missing:
            parts.append("<p class='note'>not in the time series, not drawn: "
                         + escape_html("; ".join(f"{sig} of {lab}" for lab, sig in missing)) + "</p>")
    return page(title, parts, len(specs))


def plot_block(fid: str, fig) -> str:
    """A plotly figure's place in a page of :func:`page`: its div and its spec (JSON)."""
    import plotly.io as pio
    spec = pio.to_json(fig, validate=False, pretty=False)
    return (f"<div class='plot' id='plot-{fid}'></div>"
            f"<script type='application/json' class='plot-spec' data-plot='{fid}'>{_json_for_script(spec)}</script>")


def page(title: str, parts, n_plots: int) -> str:
    """One self-contained HTML page (plotly.js embedded: no network) of the HTML ``parts``,
    whose :func:`plot_block` figures are drawn on load; ``body[data-plots]`` says how many
    there are, ``body[data-plots-rendered]`` how many were drawn (for the browser test)."""
    from plotly.offline import get_plotlyjs
    config = json.dumps(dict(responsive=True, displaylogo=False, scrollZoom=False,
                             toImageButtonOptions=dict(format="png", scale=2)))
    render = f"""
(function(){{
  var specs = document.querySelectorAll('script.plot-spec'), done = [];
  specs.forEach(function(el){{
    var fig = JSON.parse(el.textContent), id = 'plot-' + el.dataset.plot;
    done.push(Plotly.newPlot(id, fig.data, fig.layout, {config}));
  }});
  Promise.all(done).then(function(){{ document.body.dataset.plotsRendered = String(done.length); }});
}})();"""
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta name="generator" content="ddmr {escape_html(__version__)}">
<title>{escape_html(title)}</title>
<style>{_CSS}</style>
<script>{get_plotlyjs()}</script>
</head><body data-plots="{n_plots}"><main>
{chr(10).join(parts)}
<p class='meta'>Generated by ddmr {escape_html(__version__)} with plotly.js (embedded; this file needs no network).</p>
</main>
<script>{render}</script>
</body></html>
"""


def write_report(results: Results, out: Path | str, *, title: str | None = None,
                 force: bool = True) -> Path:
    """Write :func:`build_report` to ``out`` atomically; returns ``out``.

    An existing ``out`` is replaced only with ``force``
    (:func:`ddmr.analysis.outputs.output_file`).
    """
    from ..outputs import output_file
    text = build_report(results, title=title)
    with output_file(out, force=force) as target:
        target.tmp.write_text(text, encoding="utf-8")
    return Path(out)


def plot_specs(text: str) -> dict[str, dict]:
    """The plotly figures embedded in a report (for tests and tools), by plot id."""
    found = re.findall(r"<script type='application/json' class='plot-spec' data-plot='([^']+)'>(.*?)</script>",
                       text, re.S)
    return {fid: json.loads(spec.replace("<\\/", "</")) for fid, spec in found}
