"""The report's interactive plots (plotly): path vs reference and stacked time plots, with
the payload landings, the reference's switch and divergences marked; the run colours.

Plots carry at most :data:`MAX_POINTS` samples per trace: a longer signal is reduced to the
minimum and the maximum of each of ``MAX_POINTS // 2`` equal stretches, which keeps the
envelope of a chattering signal (plain striding would alias it).
"""

from __future__ import annotations

import math

import numpy as np

from ...model.plant import input_axis


MAX_POINTS = 2000
PALETTE = ("#1f77b4", "#d62728", "#ff7f0e", "#9467bd", "#17becf", "#8c564b", "#e377c2", "#7f7f7f",
           "#bcbd22", "#393b79")
PAYLOAD_COLOR = "#2ca02c"
SWITCH_COLOR = "#555555"


def color(i: int) -> str:
    """The colour of the ``i``-th run, the same in the report and the animation."""
    return PALETTE[i % len(PALETTE)]


def decimate(n: int, y: np.ndarray | None = None, max_points: int = MAX_POINTS) -> np.ndarray:
    """Indices of at most ``max_points`` of ``n`` samples that keep the envelope of ``y``.

    Without ``y``, every k-th sample (for x-y paths). The first and last samples are kept.

    >>> decimate(5).tolist()
    [0, 1, 2, 3, 4]
    >>> decimate(10, np.array([0, 9, 1, 8, 2, 7, 3, 6, 4, 5.]), max_points=6).tolist()
    [0, 1, 5, 6, 9]
    """
    if n <= max_points:
        return np.arange(n)
    if y is None:
        step = math.ceil((n - 1) / (max_points - 1))
        return np.unique(np.r_[np.arange(0, n, step), n - 1])
    buckets = max(max_points // 2 - 1, 1)
    k = math.ceil(n / buckets)
    padded = np.pad(np.asarray(y, float), (0, buckets * k - n), mode="edge").reshape(buckets, k)
    offsets = np.arange(buckets) * k
    idx = np.r_[0, offsets + np.argmin(padded, axis=1), offsets + np.argmax(padded, axis=1), n - 1]
    return np.unique(np.minimum(idx, n - 1))


def _events(runs) -> list[tuple[float, str, str]]:
    """(time, text, colour) of what is marked on the time axes: payload landings, the
    reference's switch, a divergence."""
    out = {}
    for r in runs:
        for p in r.payloads:
            out.setdefault((p["time_s"], "payload"), (f"{p['mass_kg']:g} kg payload lands", PAYLOAD_COLOR))
        traj = r.scenario.get("trajectory", {})
        if traj.get("kind") == "sine_then_line":
            out.setdefault((traj["switch_time_s"], "switch"), ("reference: sine → line", SWITCH_COLOR))
        if r.diverged_at_s is not None:
            out[(r.diverged_at_s, r.label)] = (diverged_text(r), "#000000")
    return [(t, text, c) for (t, _), (text, c) in sorted(out.items())]


def diverged_text(run) -> str:
    """How a diverged run is marked, in the report and the animation."""
    return f"{run.label} diverged at t = {run.diverged_at_s:.4g} s"


def _trace(go, x, y, *, name, color_, group, show, dash=None, width=1.6, opacity=1.0):
    return go.Scatter(x=np.asarray(x, np.float32), y=np.asarray(y, np.float32), mode="lines",
                      name=name, legendgroup=group, showlegend=show, opacity=opacity,
                      line=dict(color=color_, dash=dash, width=width))


def time_figure(runs, panels, title: str):
    """Stacked time plots sharing t; ``panels``: [(signal, axis label, [extra (signal, style)])]."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots
    fig = make_subplots(rows=len(panels), cols=1, shared_xaxes=True, vertical_spacing=0.06)
    shown = set()
    missing = set()
    for row, (sig, ylabel, extras) in enumerate(panels, 1):
        refs_drawn = []
        for i, r in enumerate(runs):
            t = r.t_s
            if sig not in r.signals:
                missing.add((r.label, sig))
                continue
            y = r.signals[sig]
            idx = decimate(len(t), y)
            fig.add_trace(_trace(go, t[idx], y[idx], name=r.label, color_=color(i), group=r.label,
                                 show=r.label not in shown), row=row, col=1)
            shown.add(r.label)
            for other, style in extras:
                if other not in r.signals:
                    missing.add((r.label, other))
                    continue
                yo = r.signals[other]
                if style == "reference":
                    if any(len(yo) == len(p) and np.array_equal(yo, p) for p in refs_drawn):
                        continue
                    refs_drawn.append(yo)
                    name = "reference" + (f" ({r.label})" if len(refs_drawn) > 1 else "")
                    idx = decimate(len(t), yo)
                    fig.add_trace(_trace(go, t[idx], yo[idx], name=name, color_="black", group=name,
                                         show=name not in shown, dash="dot", width=1.2), row=row, col=1)
                    shown.add(name)
                else:
                    name = f"{r.label}: command"
                    idx = decimate(len(t), yo)
                    fig.add_trace(_trace(go, t[idx], yo[idx], name=name, color_=color(i), group=name,
                                         show=name not in shown, dash="dash", width=1.1, opacity=0.8),
                                  row=row, col=1)
                    shown.add(name)
        fig.update_yaxes(title_text=ylabel, row=row, col=1)
    fig.update_xaxes(title_text="t [s]", row=len(panels), col=1)
    for k, (t, text, c) in enumerate(_events(runs)):
        fig.add_vline(x=t, line=dict(color=c, dash="dot", width=1.5), row="all", col=1)
        # alternate sides so that two close events (payload at 5 s, switch at 2π s) stay readable
        fig.add_annotation(x=t, y=1.0, xref="x", yref="paper", text=f" {text} ", showarrow=False,
                           yanchor="bottom", xanchor="right" if k % 2 == 0 else "left",
                           font=dict(size=10, color=c))
    fig.update_layout(title=dict(text=title, x=0.0, xanchor="left", y=0.995, yanchor="top"),
                      height=150 + 210 * len(panels), template="plotly_white",
                      margin=dict(l=70, r=20, t=95, b=50), hovermode="x unified",
                      legend=dict(orientation="h", yanchor="bottom", y=1.035, x=0.0, xanchor="left"))
    return fig, sorted(missing)


def path_figure(runs, title: str):
    import plotly.graph_objects as go
    fig = go.Figure()
    refs = []
    for i, r in enumerate(runs):
        xr, yr = r.signals["x_r"], r.signals["y_r"]
        if not any(len(xr) == len(a) and np.array_equal(xr, a) and np.array_equal(yr, b) for a, b in refs):
            refs.append((xr, yr))
            name = "reference" + (f" ({r.label})" if len(refs) > 1 else "")
            idx = decimate(len(xr))
            fig.add_trace(_trace(go, xr[idx], yr[idx], name=name, color_="black", group=name, show=True,
                                 dash="dot", width=1.3))
    for i, r in enumerate(runs):
        idx = decimate(len(r.t_s))
        fig.add_trace(_trace(go, r.signals["x"][idx], r.signals["y"][idx], name=r.label, color_=color(i),
                             group=r.label, show=True))
    for i, r in enumerate(runs):
        if r.diverged_at_s is not None:         # where it was last seen before the state blew up
            fig.add_trace(go.Scatter(
                x=[float(r.signals["x"][-1])], y=[float(r.signals["y"][-1])], mode="markers",
                name=diverged_text(r), legendgroup=r.label, showlegend=True,
                marker=dict(symbol="x", size=12, color=color(i), line=dict(color="black", width=1))))
    landed = False
    for i, r in enumerate(runs):
        for p in r.payloads:
            k = int(np.searchsorted(r.t_s, p["time_s"]))
            if k < len(r.t_s):
                fig.add_trace(go.Scatter(
                    x=[float(r.signals["x"][k])], y=[float(r.signals["y"][k])], mode="markers",
                    name=f"payload lands ({p['mass_kg']:g} kg at {p['time_s']:g} s)", legendgroup="payload",
                    showlegend=not landed, marker=dict(symbol="square", size=10, color=PAYLOAD_COLOR,
                                                       line=dict(color=color(i), width=2))))
                landed = True
    fig.update_xaxes(title_text="x [m]")
    fig.update_yaxes(title_text="y [m]", scaleanchor="x", scaleratio=1)   # equal aspect
    fig.update_layout(title=dict(text=title, x=0.0, xanchor="left"), height=430, template="plotly_white",
                      margin=dict(l=70, r=20, t=90, b=50),
                      legend=dict(orientation="h", yanchor="bottom", y=1.02, x=0.0, xanchor="left"))
    return fig


def figures(runs) -> list[tuple[str, object, list]]:
    """(id, plotly figure, [(run, missing signal)]) of every plot of the report."""
    vs = " vs ".join(r.label for r in runs) if len(runs) <= 2 else f"{len(runs)} runs"
    dc = any(r.is_dc for r in runs)
    u_label, u_what = input_axis(r.actuator_kind for r in runs)
    out = [("path", path_figure(runs, f"Path driven vs reference (x–y, equal scales): {vs}"), [])]
    out.append(("errors", *time_figure(runs, [
        ("e_x", "e_x [m]", []), ("e_y", "e_y [m]", []), ("e_theta", "e_θ [rad]", []),
        ("position_error", "position error [m]", [])],
        f"Tracking errors (robot frame) and distance to the reference point: {vs}")))
    out.append(("velocities", *time_figure(runs, [
        ("v", "v [m/s]", [("v_c", "command"), ("v_r", "reference")]),
        ("omega", "ω [rad/s]", [("omega_c", "command"), ("omega_r", "reference")])],
        f"Linear and angular velocity against their commands (dashed) and the reference (dotted): {vs}")))
    out.append(("voltages", *time_figure(runs, [("u_R", f"u_R, right {u_label}", []),
                                                  ("u_L", f"u_L, left {u_label}", [])],
                                          f"Wheel {u_what}: {vs}")))
    if dc:
        out.append(("currents", *time_figure(runs, [("i_R", "i_R, right current [A]", []),
                                                      ("i_L", "i_L, left current [A]", [])],
                                              f"Armature currents: {vs}")))
    out.append(("torques", *time_figure(runs, [("tau_R", "τ_R, right torque [N m]", []),
                                                 ("tau_L", "τ_L, left torque [N m]", [])],
                                         f"Wheel torques: {vs}")))
    return out
