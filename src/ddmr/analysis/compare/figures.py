"""``figures/*.png``: the single runs overlaid (matplotlib), in the colours of the report."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np

from .outcome import Outcome, title
from .ranking import rank_text


def ranking_positions(o: Outcome) -> dict[str, int]:
    """Each combination's place in the ranking, from 1 (the ideal-wheel ones after the others)."""
    return {r["controller"]: k for k, r in enumerate(o.records, 1)}


def input_label(runs) -> tuple[str, str]:
    """The axis label of the wheel inputs of ``runs`` and what they are (plural)."""
    from ...model.plant import input_axis
    return input_axis(r.actuator_kind for r in runs)


def line_dash(i: int) -> str | None:
    """Beyond the palette's colours, the runs are told apart by the line: dashed, then dotted."""
    from ..report import PALETTE
    return (None, "dash", "dot")[(i // len(PALETTE)) % 3]


_MPL_DASH = {None: "-", "dash": "--", "dot": ":"}


def write_figures(o: Outcome, directory: Path) -> list[Path]:
    """The report's plots as PNG: paths, position error (linear and logarithmic), v and ω
    against the reference, and each combination's wheel inputs (one row each, best first).
    The runs are drawn best on top; the payload landings and the reference's switch are marked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from ..report import PAYLOAD_COLOR, SWITCH_COLOR, color, decimate
    directory.mkdir(exist_ok=True)
    runs, vs = o.runs, title(o, sweep=False)
    rank_of = ranking_positions(o)                  # the place in the ranking (the ideal-wheel runs after the others)
    text_of = {r["controller"]: rank_text(r) for r in o.records}
    first = max(runs, key=lambda r: len(r.t_s))
    traj = first.scenario.get("trajectory", {})
    written = []

    def style(i, r):
        return dict(color=color(i), ls=_MPL_DASH[line_dash(i)], lw=1.1, alpha=0.9,
                    zorder=3 + len(runs) - rank_of[r.label])          # the best on top

    def label(r):
        return f"{text_of[r.label]} {r.label}" + (" (diverged)" if r.diverged_at_s is not None else "")
    placed = {label(r): rank_of[r.label] for r in runs}

    end = max(r.t_end_s if len(r.t_s) else 0.0 for r in runs)

    def events(ax):                     # those within the runs
        for pl in first.payloads:
            if pl["time_s"] <= end:
                ax.axvline(pl["time_s"], color=PAYLOAD_COLOR, ls=":", lw=1.3,
                           label=f"{pl['mass_kg']:g} kg payload lands")
        if traj.get("kind") == "sine_then_line" and traj["switch_time_s"] <= end:
            ax.axvline(traj["switch_time_s"], color=SWITCH_COLOR, ls="-.", lw=0.9, label="reference: sine → line")

    def save(fig, name, axes, legend=True):
        for ax in axes:
            ax.grid(True, alpha=0.3)
        if legend:
            pairs = dict(zip(*reversed(axes[0].get_legend_handles_labels())))     # label -> handle, once each

            def order(text):            # the reference, the runs by rank, then the events
                return (0, 0) if text == "reference" else (1, placed[text]) if text in placed else (2, 0)
            labels = sorted(pairs, key=order)
            fig.legend([pairs[k] for k in labels], labels, loc="upper left", bbox_to_anchor=(0.795, 0.93),
                       fontsize=7, frameon=False)
            fig.tight_layout(rect=(0, 0, 0.79, 1))
        path = directory / f"{name}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    def lines(ax, sig, *, floor=None):
        for i, r in enumerate(runs):
            if sig in r.signals:
                idx = decimate(len(r.t_s), r.signals[sig], 4000)
                y = r.signals[sig][idx]
                ax.plot(r.t_s[idx], y if floor is None else np.maximum(y, floor), label=label(r), **style(i, r))
                if r.diverged_at_s is not None and len(idx):        # its last sample before the divergence
                    ax.plot(r.t_s[-1], y[-1] if floor is None else max(y[-1], floor), "x", color=color(i), ms=8)

    def reference(ax, sig):
        if sig in first.signals:
            idx = decimate(len(first.t_s), first.signals[sig], 4000)
            ax.plot(first.t_s[idx], first.signals[sig][idx], color="black", ls="--", lw=1.0, label="reference",
                    zorder=4 + len(runs))

    # paths (equal scales)
    fig, ax = plt.subplots(figsize=(12.0, 4.4))
    idx = decimate(len(first.t_s), None, 8000)
    ax.plot(first.signals["x_r"][idx], first.signals["y_r"][idx], color="black", ls="--", lw=1.0,
            label="reference", zorder=4 + len(runs))
    for i, r in enumerate(runs):
        k = decimate(len(r.t_s), None, 8000)
        ax.plot(r.signals["x"][k], r.signals["y"][k], label=label(r), **style(i, r))
        if r.diverged_at_s is not None and len(k):
            ax.plot(r.signals["x"][-1], r.signals["y"][-1], "x", color=color(i), ms=9)
    for pl in first.payloads:
        j = int(np.searchsorted(first.t_s, pl["time_s"]))
        if j < len(first.t_s):
            ax.plot(first.signals["x_r"][j], first.signals["y_r"][j], "s", color=PAYLOAD_COLOR, ms=7,
                    label=f"reference at the payload landing ({pl['time_s']:g} s)", zorder=5 + len(runs))
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"Path driven vs reference (equal scales): {vs}", fontsize=9)
    save(fig, "path", [ax])
    # position error, linear and logarithmic
    fig, axes = plt.subplots(2, 1, figsize=(12.0, 6.4), sharex=True)
    lines(axes[0], "position_error")
    lines(axes[1], "position_error", floor=1e-6)
    radius = o.plan.base.metrics.capture_radius_m
    for ax in axes:
        events(ax)
    axes[1].axhline(radius, color="0.4", ls="--", lw=0.8)
    axes[1].text(0.005, radius, f" capture radius {radius:g} m", transform=axes[1].get_yaxis_transform(),
                 fontsize=7, color="0.3", va="bottom", zorder=10 + len(runs),
                 bbox=dict(facecolor="white", edgecolor="none", alpha=0.8, pad=1.0))
    axes[1].set_yscale("log")
    axes[0].set_ylabel("position error [m]")
    axes[1].set_ylabel("position error [m]\n(log scale, floored at 1e-6 m)")
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title(f"Distance to the reference point: {vs}", fontsize=9)
    save(fig, "position_error", axes)
    # velocities against the reference
    fig, axes = plt.subplots(2, 1, figsize=(12.0, 6.4), sharex=True)
    for ax, sig, ref, ylabel in zip(axes, ("v", "omega"), ("v_r", "omega_r"), ("v [m/s]", "ω [rad/s]")):
        lines(ax, sig)
        reference(ax, ref)
        events(ax)
        ax.set_ylabel(ylabel)
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title(f"Linear and angular velocity against the reference: {vs}", fontsize=9)
    save(fig, "velocities", axes)
    # wheel inputs: one row per combination, best first (overlaid, chattering inputs hide the others)
    u, what = input_label(runs)
    order = sorted(range(len(runs)), key=lambda i: rank_of[runs[i].label])
    fig, axes = plt.subplots(len(runs), 2, figsize=(12.0, 1.0 + 1.25 * len(runs)), sharex=True,
                             sharey=len({r.actuator_kind for r in runs}) == 1, squeeze=False)
    for row, i in enumerate(order):
        r = runs[i]
        for col, sig in enumerate(("u_R", "u_L")):
            ax = axes[row, col]
            if sig in r.signals:
                idx = decimate(len(r.t_s), r.signals[sig], 4000)
                ax.plot(r.t_s[idx], r.signals[sig][idx], color=color(i), lw=0.8)
            events(ax)
            ax.tick_params(labelsize=7)
            ax.text(0.005, 0.96, label(r), transform=ax.transAxes, fontsize=7.5, va="top", zorder=10,
                    bbox=dict(facecolor="white", edgecolor="0.7", alpha=0.85, pad=1.5))
        axes[row, 0].set_ylabel(input_label([r])[0].rsplit(" ", 1)[1], fontsize=7)      # the row's own unit
    axes[0, 0].set_title(f"u_R, right wheel: {u}", fontsize=8)
    axes[0, 1].set_title(f"u_L, left wheel: {u}", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle("\n".join(textwrap.wrap(f"Wheel {what}, one row per combination (best first): {vs}", 160)),
                 fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.35 / fig.get_size_inches()[1]))
    save(fig, "voltages", axes[:, 0], legend=False)
    return written
