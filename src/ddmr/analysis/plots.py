"""Figures of the paper (Figs 4-21), PID and SMC overlaid, payload time marked."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..model.plant import input_axis  # noqa: E402
from ..sim.result import SimResult  # noqa: E402

STYLE = {"pid": dict(color="tab:blue", lw=1.4, zorder=3), "smc": dict(color="tab:red", lw=1.0, alpha=0.75, zorder=2)}
LABEL = {"pid": "KBBC + PID", "smc": "KBBC + SMC"}
REF_STYLE = dict(color="black", lw=1.0, ls="--", label="reference", zorder=4)

# (paper figure number, file stem, signal, y label, title) for each scenario
_TIME_FIGS = [
    ("x_error", "e_x", "$e_x$ (robot frame) [m]", "x error"),
    ("y_error", "e_y", "$e_y$ (robot frame) [m]", "y error"),
    ("heading_error", "e_theta", r"$e_\theta$ [rad]", "heading error"),
    ("angular_velocity", "omega", r"$\omega$ [rad/s]", "angular velocity"),
    ("linear_velocity", "v", "$v$ [m/s]", "linear velocity"),
    ("left_torque", "tau_L", r"$\tau_L$ [N m]", "left wheel torque"),
    ("right_torque", "tau_R", r"$\tau_R$ [N m]", "right wheel torque"),
]
_REF_OF = {"omega": "omega_r", "v": "v_r"}
FIGURE_FORMATS = ("png", "pdf")


def save_figure(fig, path: Path, formats=("png",), dpi: int = 120) -> list[Path]:
    """Save ``fig`` as ``path`` with each suffix in ``formats`` (``"png"``, ``"pdf"``), close it,
    and return the paths written. PDFs carry no creation date, so they are reproducible."""
    out = []
    for fmt in formats:
        if fmt not in FIGURE_FORMATS:
            raise ValueError(f"`formats` must be among {FIGURE_FORMATS}, got {fmt!r}.")
        target = Path(path).with_suffix(f".{fmt}")
        fig.savefig(target, dpi=dpi, metadata={"CreationDate": None} if fmt == "pdf" else None)
        out.append(target)
    plt.close(fig)
    return out


def _note(fig, note: str | None, floor: float) -> float:
    """Write ``note`` (the version and the parameters' provenance) along the bottom of
    ``fig``, wrapped to its width; returns the fraction of the height to keep free for it
    (at least ``floor``)."""
    if not note:
        return 0.0
    fig.text(0.01, 0.005, note, fontsize=6.5, color="0.35", ha="left", va="bottom", wrap=True)
    width_pt, height_pt = fig.get_size_inches() * 72.0
    lines = max(1, -(-int(len(note) * 3.4) // int(width_pt * 0.97)))     # about 3.4 pt a character
    return max(floor, (lines * 8.0 + 3.0) / height_pt)


def _finish(fig, ax, path: Path, payload_s: float | None, note: str | None, formats=("png",)) -> list[Path]:
    if payload_s is not None:
        ax.axvline(payload_s, color="tab:green", ls=":", lw=1.5, label=f"payload lands ({payload_s:g} s)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    bottom = _note(fig, note, 0.03)
    fig.tight_layout(rect=(0, bottom, 1, 1))
    return save_figure(fig, path, formats)


def plot_paths(runs: Mapping[str, SimResult], path: Path, title: str, *, note: str | None = None,
               reference_only: bool = False, formats=("png",)) -> list[Path]:
    """Reference path and the driven paths in the x-y plane."""
    fig, ax = plt.subplots(figsize=(9.0, 3.6))
    first = next(iter(runs.values()))
    ax.plot(first["x_r"], first["y_r"], **REF_STYLE)
    if not reference_only:
        for name, r in runs.items():
            ax.plot(r["x"], r["y"], label=LABEL.get(name, name), **STYLE.get(name, {}))
        pay = first.meta.get("payload")
        if pay is not None:
            for name, r in runs.items():
                k = int(np.searchsorted(r.t_s, pay.time_s))
                if k < len(r.t_s):
                    ax.plot(r["x"][k], r["y"][k], "o", color=STYLE.get(name, {}).get("color"), ms=6)
            ax.plot([], [], "o", color="0.4", label=f"payload lands ({pay.time_s:g} s)")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    ax.set_aspect("equal", adjustable="datalim")
    return _finish(fig, ax, path, None, note, formats)


def plot_signal(runs: Mapping[str, SimResult], signal: str, ylabel: str, path: Path, title: str,
                *, note: str | None = None, reference: str | None = None, formats=("png",)) -> list[Path]:
    """One signal against time for each run (PID and SMC overlaid)."""
    fig, ax = plt.subplots(figsize=(7.5, 3.6))
    first = next(iter(runs.values()))
    if reference:
        ax.plot(first.t_s, first[reference], **REF_STYLE)
    for name, r in runs.items():
        ax.plot(r.t_s, r[signal], label=LABEL.get(name, name), **STYLE.get(name, {}))
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    pay = first.meta.get("payload")
    return _finish(fig, ax, path, pay.time_s if pay is not None else None, note, formats)


def plot_mass(run: SimResult, path: Path, title: str, *, note: str | None = None,
              formats=("png",)) -> list[Path]:
    fig, ax = plt.subplots(figsize=(7.5, 3.2))
    ax.plot(run.t_s, run["mass"], color="tab:green", label="m (robot + payload)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("total mass [kg]")
    ax.set_ylim(0, max(run["mass"].max() * 1.2, 1.0))
    ax.set_title(title)
    pay = run.meta.get("payload")
    return _finish(fig, ax, path, pay.time_s if pay is not None else None, note, formats)


def paper_figures(nominal: Mapping[str, SimResult], payload: Mapping[str, SimResult], out_dir: Path,
                  *, setting: str, note: str | None = None, formats=("png",)) -> list[Path]:
    """Write ``fig04_*`` … ``fig21_*`` (one file per format) into ``out_dir``; returns their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    kw = dict(note=note, formats=formats)
    paths = [*plot_paths(nominal, out_dir / "fig04_reference_path.png",
                         "Fig 4 - reference path: sinusoid, then a line from t = 2π s",
                         reference_only=True, **kw),
             *plot_paths(nominal, out_dir / "fig05_tracking.png",
                         f"Fig 5 - path tracking, PID vs SMC, no payload ({setting})", **kw)]
    for i, (stem, sig, ylabel, what) in enumerate(_TIME_FIGS):
        paths += plot_signal(nominal, sig, ylabel, out_dir / f"fig{6 + i:02d}_{stem}.png",
                             f"Fig {6 + i} - {what}, PID vs SMC, no payload ({setting})",
                             reference=_REF_OF.get(sig), **kw)
    paths += plot_mass(next(iter(payload.values())), out_dir / "fig13_total_mass.png",
                       "Fig 13 - total mass of the robot", **kw)
    paths += plot_paths(payload, out_dir / "fig14_tracking_payload.png",
                        f"Fig 14 - path tracking, PID vs SMC, with payload ({setting})", **kw)
    for i, (stem, sig, ylabel, what) in enumerate(_TIME_FIGS):
        paths += plot_signal(payload, sig, ylabel, out_dir / f"fig{15 + i:02d}_{stem}_payload.png",
                             f"Fig {15 + i} - {what}, PID vs SMC, with payload ({setting})",
                             reference=_REF_OF.get(sig), **kw)
    return paths


def plot_position_error_settings(runs: Mapping[str, SimResult], path: Path, title: str,
                                 *, note: str | None = None, formats=("png",)) -> list[Path]:
    """Position error against time (log scale) for several runs, e.g. sampled vs continuous."""
    fig, ax = plt.subplots(figsize=(7.5, 3.8))
    for label, r in runs.items():
        ax.semilogy(r.t_s, np.maximum(r["position_error"], 1e-6), label=label, lw=1.1)
    ax.axhline(0.05, color="0.3", lw=0.8, ls="--", label="capture radius 5 cm")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("position error [m]")
    ax.set_title(title)
    first = next(iter(runs.values()))
    pay = first.meta.get("payload")
    return _finish(fig, ax, path, pay.time_s if pay is not None else None, note, formats)


RUN_FIGURES = {
    "path": None,
    "errors": [("e_x", "$e_x$ [m]", None), ("e_y", "$e_y$ [m]", None), ("e_theta", r"$e_\theta$ [rad]", None)],
    "velocities": [("v", "$v$ [m/s]", ("v_c", "v_r")), ("omega", r"$\omega$ [rad/s]", ("omega_c", "omega_r"))],
    "wheels": [("u_R", "wheel command", ("u_L",)), ("tau_R", r"$\tau$ [N m]", ("tau_L",)),
               ("i_R", "current [A]", ("i_L",))],
}


def run_figures(result: SimResult, out_dir: Path, which, *, title: str, note: str | None = None,
                formats=("png",), progress=None) -> list[Path]:
    """Figures of one run: ``path``, ``errors``, ``velocities``, ``wheels``, one file per format.
    ``progress(done, total)`` is called before each figure and after the last."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    events = [p.time_s for p in result.meta.get("payloads", ())]
    tick = progress or (lambda done, total: None)
    for i, name in enumerate(which):
        tick(i, len(which))
        if name == "path":
            paths += plot_paths({title: result}, out_dir / "path.png", f"Path vs reference - {title}",
                                note=note, formats=formats)
            continue
        plant = result.meta.get("plant")
        panels = [p for p in RUN_FIGURES[name] if p[0] in result.signals
                  and not (p[0] == "tau_R" and plant is not None and plant.is_velocity)]   # (no torques: all 0)
        fig, axes = plt.subplots(len(panels), 1, figsize=(8.0, 2.4 * len(panels) + 0.6), sharex=True,
                                 squeeze=False)
        for ax, (sig, ylabel, extra) in zip(axes[:, 0], panels):
            if sig == "u_R":
                ylabel = input_axis([plant.actuator.name if plant is not None else
                                     ("dc" if "i_R" in result.signals else "torque")])[0]
            ax.plot(result.t_s, result[sig], lw=1.1, label=sig)
            for other in extra or ():
                style = dict(ls="--", lw=1.0, color="black") if other.endswith("_r") else dict(lw=1.0)
                ax.plot(result.t_s, result[other], label=other, **style)
            for t in events:
                ax.axvline(t, color="tab:green", ls=":", lw=1.3)
            ax.set_ylabel(ylabel)
            ax.grid(True, alpha=0.3)
            ax.legend(loc="best", fontsize=7)
        axes[-1, 0].set_xlabel("t [s]")
        axes[0, 0].set_title(f"{name} - {title}" + (" (dotted: payload events)" if events else ""))
        bottom = _note(fig, note, 0.02)
        fig.tight_layout(rect=(0, bottom, 1, 1))
        paths += save_figure(fig, out_dir / f"{name}.png", formats, dpi=110)
    tick(len(which), len(which))
    return paths
