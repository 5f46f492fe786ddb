"""``DIR/report.html`` of ``ddmr tune``: the convergence, the Pareto front, the gains'
importance, and the tuned against the starting gains on held-out draws (one page, plotly.js
inside, as ``ddmr report``)."""

from __future__ import annotations

import math

import numpy as np


def escape_html(s) -> str:
    from .report import escape_html as esc
    return esc(str(s))


def build(doc: dict, held: dict) -> str:
    """The page of a study's ``tuning.json`` document ``doc`` and the held-out metrics
    ``held`` (``{"start": metrics, "tuned": metrics}``)."""
    import plotly.graph_objects as go
    from .report import page, plot_block
    loop = doc["loop"]
    title = f"ddmr tune: controller.{loop} over {doc['robustness_runs']} robustness runs"
    done = [t for t in doc["trials"] if t["state"] == "complete"]
    parts = [f"<h1>{escape_html(title)}</h1>",
             f"<p class='meta'>scenario {escape_html(doc['scenario'])} · sweep {escape_html(doc['sweep'])} · sampler "
             f"{escape_html(doc['sampler'] if len(doc['objectives']) == 1 else 'NSGA-II')} (seed {doc['seed']}) · "
             f"{doc['trials_complete']} trials completed, {doc['trials_pruned']} pruned ({escape_html(doc['pruning'])}) · "
             f"{doc['wall_time_s']:.1f} s this session</p>", "<h2>Gains</h2>", _gains_table(doc),
             *[f"<p class='note'>{escape_html(line)}</p>" for line in doc.get("not_tuned", [])],
             *([f"<p class='meta'>{doc['trials_invalid']} of the pruned trials had a filter shorter than the control "
                "period (a scenario ddmr run refuses): pruned before they were simulated</p>"]
               if doc.get("trials_invalid") else []),
             "<h2>Held-out draws</h2>", _held_table(doc)]
    figs = []
    x = [t["number"] for t in done]
    y = [t["values"][0] for t in done]
    best = np.minimum.accumulate(y) if y else []
    fig = go.Figure([go.Scatter(x=x, y=y, mode="markers", name="trial"),
                     go.Scatter(x=x, y=list(best), mode="lines", name="best so far")])
    fig.update_layout(title="Convergence: the objective of each trial [m]", xaxis_title="trial",
                      yaxis_title="objective J [m]", yaxis_type="log")
    figs.append(("convergence", fig))
    if doc.get("pareto"):
        fig = go.Figure([go.Scatter(x=[t["values"][0] for t in done], y=[t["values"][1] for t in done],
                                    mode="markers", name="trial", opacity=0.5),
                         go.Scatter(x=[t["values"][0] for t in doc["pareto"]],
                                    y=[t["values"][1] for t in doc["pareto"]], mode="markers", name="Pareto front",
                                    marker=dict(size=10, symbol="diamond"))])
        fig.update_layout(title="Pareto front: error against energy", xaxis_title="objective J [m]",
                          yaxis_title="mean electrical energy [J]", xaxis_type="log")
        figs.append(("pareto", fig))
    if doc.get("importance"):
        imp = doc["importance"]
        fig = go.Figure([go.Bar(x=list(imp), y=list(imp.values()))])
        fig.update_layout(title="Importance of each gain to the objective (optuna.importance, its default evaluator)",
                          xaxis_title="gain", yaxis_title="importance [-]")
        figs.append(("importance", fig))
    traces = []
    for name, m in held.items():
        e = np.where(m["ok"], m["max_position_error_late_m"], np.nan)
        traces.append(go.Histogram(x=e[np.isfinite(e)], name=f"{name} gains", opacity=0.6, nbinsx=40))
    fig = go.Figure(traces)
    fig.update_layout(barmode="overlay", title="Held-out draws: max position error after the window start, "
                      "starting vs tuned gains", xaxis_title="max_position_error_late_m [m]", yaxis_title="runs")
    figs.append(("held_out", fig))
    parts += ["<h2>Plots</h2>"] + [plot_block(fid, f) for fid, f in figs]
    return page(title, parts, len(figs))


def _g(v) -> str:
    return "–" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.4g}"


def _gains_table(doc: dict) -> str:
    rows = "".join(f"<tr><td>{escape_html(k['key'])}</td><td class='num'>{_g(doc['start'][k['key']])}</td>"
                   f"<td class='num'>{_g(doc['best'][k['key']])}</td><td class='num'>{_g(k['low'])} – {_g(k['high'])}"
                   f"{' (log)' if k['log'] else ''}</td></tr>" for k in doc["knobs"])
    return ("<table><tr><th>gain</th><th>start</th><th>tuned</th><th>searched</th></tr>" + rows + "</table>")


def _held_table(doc: dict) -> str:
    h = doc["held_out"]
    keys = [("p95_error_m", "p95 max error after the window start [m]"), ("mean_saturated", "mean saturated fraction"),
            ("mean_chatter", "mean chatter (TV / TV_chatter, at most 1)"), ("diverged_fraction", "diverged fraction"),
            ("mean_energy_j", "mean electrical energy [J]"), ("objective", "objective J [m]")]
    rows = "".join(f"<tr><td>{escape_html(label)}</td><td class='num'>{_g(h['start'][k])}</td>"
                   f"<td class='num'>{_g(h['tuned'][k])}</td></tr>" for k, label in keys)
    return (f"<p class='meta'>{h['runs']} fresh draws (seed {h['seed']}) of the sweep's distributions</p>"
            "<table><tr><th></th><th>starting gains</th><th>tuned gains</th></tr>" + rows + "</table>")
