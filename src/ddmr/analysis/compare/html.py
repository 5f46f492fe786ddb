"""``report.html``: the ranking and the single runs overlaid, in the style of ``ddmr report``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ... import __version__
from .figures import input_label, line_dash, ranking_positions
from .outcome import Outcome, grouped_warnings, notes, plan_description, ranked_by_text, table_columns, title
from .ranking import IDEAL_LABEL, rank_text


def _plots(o: Outcome) -> list[tuple[str, object]]:
    """The report's plotly figures (:mod:`ddmr.analysis.report`'s), the runs drawn worst
    first so that the best is on top, listed best first, each in its colour of the ranking
    table; the legend beside the plot when there are many."""
    from ..report import path_figure, time_figure, color
    vs = title(o, sweep=False)
    index = {r.label: i for i, r in enumerate(o.runs)}
    rank_of = ranking_positions(o)                  # the place in the ranking (the ideal-wheel runs after the others)
    text_of = {r["controller"]: rank_text(r) for r in o.records}
    runs = sorted(o.runs, key=lambda r: -rank_of[r.label])
    u, what = input_label(runs)
    figs = [
        ("path", path_figure(runs, f"Path driven vs reference (x–y, equal scales): {vs}")),
        ("errors", time_figure(runs, [("position_error", "position error [m]", [])],
                                f"Distance to the reference point: {vs}")[0]),
        ("velocities", time_figure(runs, [("v", "v [m/s]", [("v_r", "reference")]),
                                           ("omega", "ω [rad/s]", [("omega_r", "reference")])],
                                    f"Linear and angular velocity against the reference (dotted): {vs}")[0]),
        ("voltages", time_figure(runs, [("u_R", f"u_R, right {u}", []), ("u_L", f"u_L, left {u}", [])],
                                  f"Wheel {what}: {vs}")[0]),
    ]
    for fid, fig in figs:
        for trace in fig.data:
            i = index.get(trace.legendgroup)
            # the legend: the reference, the runs best first, then the markers
            trace.legendrank = 100 if str(trace.name).startswith("reference") else 2000
            if i is None:
                continue
            trace.legendrank = 200 + rank_of[trace.legendgroup]
            if trace.mode == "lines":
                trace.line.color = color(i)
                trace.line.dash = line_dash(i)          # beyond the palette's colours: dashed, dotted
                if trace.name == trace.legendgroup:
                    trace.name = f"{text_of[trace.legendgroup]} {trace.legendgroup}"
            elif trace.marker is not None and trace.marker.symbol == "x":      # where a run diverged
                trace.marker.color = color(i)
        if fid == "path":                       # a payload marker per run (and landing), edged in its colour
            owners = iter([r.label for r in runs for pl in r.payloads
                           if int(np.searchsorted(r.t_s, pl["time_s"])) < len(r.t_s)])
            for trace in fig.data:
                if trace.legendgroup == "payload":
                    trace.marker.line.color = color(index[next(owners)])
        if len(runs) > 4:
            fig.update_layout(legend=dict(orientation="v", x=1.01, xanchor="left", y=1.0, yanchor="top"),
                              margin=dict(r=230), height=max(fig.layout.height or 0, 170 + 26 * len(runs)))
    return figs


def _ranking_html(o: Outcome) -> str:
    from ..report import escape_html, color
    cols = table_columns(o)
    index = {c.id: i for i, c in enumerate(o.plan.combos)}
    head = "<tr><th>#</th><th>controller</th><th>status</th>" + "".join(f"<th>{escape_html(h)}</th>" for h, _ in cols)
    body = ""
    for k, r in enumerate(o.records):
        if r.get("ideal_wheels") and (k == 0 or not o.records[k - 1].get("ideal_wheels")):
            body += (f"<tr class='group'><td colspan={3 + len(cols)}><b>{escape_html(IDEAL_LABEL)}</b>: another robot, "
                     "ranked apart from the others (its own ranks)</td></tr>")
        swatch = f"<span class='swatch' style='background:{color(index[r['controller']])}'></span>"
        status = r["status"] + (f": {r['reason']}" if r["reason"] else "")
        body += (f"<tr data-controller='{escape_html(r['controller'])}'><td class=num>{r['rank']}</td>"
                 f"<td style='white-space:nowrap'>{swatch}{escape_html(r['controller'])}</td><td>{escape_html(status)}</td>"
                 + "".join(f"<td class=num>{escape_html(fn(r))}</td>" for _, fn in cols) + "</tr>")
    return f"<table id='ranking'>{head}</tr>{body}</table>"


def build_html(o: Outcome, *, figures=()) -> str:
    """``report.html``: what is compared, the ranking, the warnings and the single runs
    overlaid (paths, position error, v and ω, wheel inputs), in the style of ``ddmr report``
    (:mod:`ddmr.analysis.report`): one file, plotly.js inside, no network needed."""
    from ..report import escape_html, page, plot_block
    head = f"ddmr compare: {title(o)}"
    d = plan_description(o.plan)
    sets = " ".join(f"--set {s}" for s in o.plan.overrides)
    sim = (f"{d['mode']} controller, control period {1e3 * d['control_period_s']:g} ms, {d['duration_s']:g} s")
    parts = [f"<h1>{escape_html(head)}</h1>",
             f"<p class='meta'>ddmr {escape_html(__version__)} · scenario {escape_html(d['scenario'])}"
             f"{(' ' + escape_html(sets)) if sets else ''} · {escape_html(sim)} · each combination sets "
             "controller.velocity_loop (and controller.tracking) · plots: drag to zoom, double-click to reset, "
             "click a legend entry to hide it, double-click it to show it alone</p>"]
    if o.plan.sweep is not None:
        sw = d["sweep"]
        parts.append(f"<p class='meta'>sweep {escape_html(sw['file'])}: {sw['draws']:,} draws (seed {sw['seed']}) of "
                     f"{escape_html(', '.join(sw['parameters']) or 'nothing')}, the same for every combination, through "
                     "the batch engine; p50/p95 over the runs whose metric exists (a diverged run has none)</p>")
    parts += ["<h2>Ranking</h2>", f"<p class='meta'>{escape_html(ranked_by_text(o))}; – : none (never captured, "
              "a diverged run, or an empty window); run [s]: the single run's wall time</p>", _ranking_html(o)]
    parts += [f"<p class='note'>{escape_html(n)}</p>" for n in notes(o)]
    warned = grouped_warnings(o, divergences=False)
    if warned:                  # each once, with the combinations it concerns (a divergence has its note below)
        parts.append("<h2>Warnings</h2><ul class='warnings'>"
                     + "".join(f"<li><b>{escape_html(', '.join(c))}</b>: {escape_html(w)}</li>" for w, c in warned) + "</ul>")
    parts.append("<h2>The single runs</h2><p class='meta'>every combination's run on the scenario, overlaid; "
                 "dotted verticals: payload landings and other events</p>")
    parts += [f"<p class='note diverged'>{escape_html(r.label)} diverged at t = {r.diverged_at_s:.4g} s: drawn up to "
              "its last sample before the divergence</p>" for r in o.runs if r.diverged_at_s is not None]
    parts += [plot_block(fid, fig) for fid, fig in _plots(o)]
    if figures:
        parts.append("<p class='meta'>the same plots as images (the wheel inputs one row per combination): "
                     + ", ".join(f"figures/{escape_html(Path(f).name)}" for f in figures) + "</p>")
    return page(head, parts, len(_PLOT_IDS))


_PLOT_IDS = ("path", "errors", "velocities", "voltages")
