"""A sweep's figures: metric distributions, the position-error envelope, each key metric
against each swept parameter."""

from __future__ import annotations

import functools
import re
import warnings
from pathlib import Path

import numpy as np

from ...control.protocol import loop_title
from ...sweep.budget import SCATTER_RUNS
from ...sweep.spec import Column, Fixed, Seed, Sweep
from ..outputs import atomic_file

KEY_METRICS = ("max_position_error_late_m", "capture_time_s", "e_y_rms", "tau_R_peak_nm",
               "electrical_energy_j")


def subset(n: int, k: int) -> np.ndarray:
    """At most ``k`` run indices of ``0 .. n-1``, evenly spaced (all of them when ``n <= k``),
    so that a figure over them samples every grid point alike."""
    if n <= k:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, k).round().astype(np.int64))



def _numeric(col: Column) -> bool:
    if col.values is None:
        return True
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in col.values)


def draw_figures(directory: Path, per_loop: dict, traces: dict, sweep: Sweep, columns: dict[str, Column],
             n: int, law: str = "KBBC") -> None:
    """The sweep's figures, drawn in parallel (:func:`ddmr.analysis.plots.draw`); ``law``:
    the title of the base scenario's tracking law."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from .. import plots
    from ..metrics import METRIC_UNITS
    directory.mkdir(exist_ok=True)

    def save(fig, name):
        atomic_file(directory / name, lambda p: fig.savefig(p, dpi=110, format="png"), root=directory.parent)
        plt.close(fig)
        return [directory / name]

    def distribution(key):
        fig, ax = plt.subplots(figsize=(7.0, 3.6))
        done = {loop: m[key][m["ok"] & np.isfinite(m[key])] for loop, m in per_loop.items()}   # runs that completed
        every = np.concatenate(list(done.values()))
        bins = np.histogram_bin_edges(every, bins=40) if every.size else 40
        for loop, m in per_loop.items():
            x = done[loop]
            if x.size:
                ax.hist(x, bins=bins, alpha=0.6, label=f"{law} + {loop_title(loop)} ({x.size} runs)")
        ax.set_xlabel(f"{key} [{METRIC_UNITS.get(key, '-')}]")
        ax.set_ylabel("runs")
        ax.set_title(f"Distribution of {key} over the sweep, per controller")
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
        else:
            ax.text(0.5, 0.5, "no run has this metric (e.g. none captured the path)",
                    ha="center", va="center", transform=ax.transAxes)
        fig.tight_layout()
        return save(fig, f"dist_{key}.png")

    def envelope():
        """The p5-p95 envelope of the position error over time, over an evenly spaced subset."""
        fig, ax = plt.subplots(figsize=(8.0, 3.8))
        shown = 0
        for loop, (tr, t) in traces.items():
            shown = tr.shape[0]
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)       # a time with no run left
                p5, p50, p95 = (np.nanpercentile(tr, q, axis=0) for q in (5, 50, 95))
            line, = ax.semilogy(t, np.maximum(p50, 1e-7), label=f"{law} + {loop_title(loop)}, median")
            ax.fill_between(t, np.maximum(p5, 1e-7), np.maximum(p95, 1e-7), color=line.get_color(), alpha=0.25,
                            label=f"{law} + {loop_title(loop)}, p5-p95")
        ax.axhline(0.05, color="0.3", ls="--", lw=0.8, label="capture radius 5 cm")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("position error [m]")
        over = f"{shown} runs" if shown == n else f"{shown} of {n} runs (evenly spaced)"
        ax.set_title(f"Position error over {over}:\nmedian and p5-p95 band, per controller", fontsize=11)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        return save(fig, "envelope_position_error.png")

    pick = subset(n, SCATTER_RUNS)

    def against(i, key):
        """Each key metric against swept parameter ``key`` (at most SCATTER_RUNS runs per controller)."""
        col = columns[key]
        x = np.asarray(col.data[pick]) if col.values is None else np.asarray(col.values, dtype=float)[col.data[pick]]
        fig, axes = plt.subplots(1, 2, figsize=(10.0, 3.6))
        for ax, metric in zip(axes, ("max_position_error_late_m", "e_y_rms")):
            for loop, m in per_loop.items():
                y = np.where(m["ok"][pick], m[metric][pick], np.nan)      # the runs that completed
                ax.plot(x, y, ".", ms=3, alpha=0.6, label=f"{law} + {loop_title(loop)}")
            ax.set_xlabel(key)
            ax.set_ylabel(f"{metric} [{METRIC_UNITS.get(metric, '-')}]")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
        runs = "" if pick.size == n else f" ({pick.size} of {n} runs)"
        fig.suptitle(f"Metrics against {key}, per controller{runs}")
        fig.tight_layout()
        return save(fig, f"vs_{i:02d}_{re.sub(r'[^A-Za-z0-9_]+', '_', key).strip('_')}.png")

    swept = [k for k, d in sweep.parameters.items() if not isinstance(d, (Fixed, Seed)) and _numeric(columns[k])]
    plots.draw([functools.partial(distribution, key) for key in KEY_METRICS] + [envelope]
               + [functools.partial(against, i, key) for i, key in enumerate(swept)])

