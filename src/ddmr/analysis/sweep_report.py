"""A sweep's results directory: chunks written as they complete, resumable, then the
per-run table, the summary and the figures (issue 4, in progress).

Layout of ``DIR``::

    sweep.toml, base_scenario.toml   what was swept (resolved), to resume from
    chunks/LOOP_START.npz            metrics of runs START.. with velocity loop LOOP
    runs.csv (runs.parquet)          one row per run and controller: draws and metrics
    summary.json                     mean, p5, p50, p95 per metric and controller,
                                     captured and diverged fractions
    figures/*.png                    metric distributions, the position-error envelope,
                                     each key metric against each swept parameter
    metadata.json                    written last: status "complete"
"""

from __future__ import annotations

import csv
import io
import json
import re
import time
from pathlib import Path

import numpy as np
import tomli_w

from .. import __version__
from ..scenario.load import validate_data
from ..sim.batch import METRIC_KEYS, simulate_batch
from ..sweep.run import run_specs
from ..sweep.spec import Sweep, draw
from .outputs import atomic_file, output_directory

TRACE_PERIOD_S = 0.05     # the position-error envelope is kept every 50 ms
#: Files a sweep directory gains after it is created (its manifest lists them as patterns).
SWEEP_PATTERNS = ("chunks/*.npz", "runs.csv", "runs.parquet", "summary.json", "metadata.json", "figures/*.png")
KEY_METRICS = ("max_position_error_after_10s_m", "capture_time_s", "e_y_rms", "tau_R_peak_nm",
               "electrical_energy_j")


def _save_npz(path: Path, arrays: dict) -> None:
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


def _chunk_path(directory: Path, loop: str, start: int) -> Path:
    return directory / "chunks" / f"{loop}_{start:09d}.npz"


def prepare(directory: Path, sweep: Sweep, base: dict) -> None:
    """Create ``directory`` with the resolved sweep and base scenario, all at once."""
    if directory.exists():
        raise FileExistsError(directory)
    resolved = validate_data(base, source="base scenario").model_dump(mode="json", exclude_none=True)
    with output_directory(directory, kind="sweep", patterns=SWEEP_PATTERNS) as target:
        tmp = target.tmp
        (tmp / "chunks").mkdir()
        (tmp / "base_scenario.toml").write_text(tomli_w.dumps(resolved))
        (tmp / "sweep.toml").write_text(tomli_w.dumps(
            {**sweep.model_dump(mode="json", exclude_none=True), "scenario": "base_scenario.toml"}))


def _n_runs(sweep: Sweep, draws: dict) -> int:
    return len(next(iter(draws.values()))) if draws else sweep.runs


def _todo(directory: Path, sweep: Sweep, n: int, chunk_size: int) -> list[tuple[str, int]]:
    return [(loop, s) for loop in sweep.controllers for s in range(0, n, chunk_size)
            if not _chunk_path(directory, loop, s).exists()]


def counts(directory: Path, sweep: Sweep, chunk_size: int) -> tuple[int, int]:
    """(all runs over all controllers, runs still to simulate)."""
    n = _n_runs(sweep, draw(sweep))
    left = sum(min(n, s + chunk_size) - s for _, s in _todo(directory, sweep, n, chunk_size))
    return n * len(sweep.controllers), left


def compute_chunk(sweep_json: str, base: dict, loop: str, start: int, stop: int) -> dict:
    """Metrics (and position-error traces) of runs ``start..stop`` with velocity loop ``loop``.

    A pure function of its arguments, so any process (a Dask worker included) computes the
    same numbers."""
    sweep = Sweep.model_validate_json(sweep_json)
    draws = draw(sweep)
    specs = run_specs(sweep, base, draws, loop, range(start, stop))
    every = max(1, int(round(TRACE_PERIOD_S / specs[0].sim_kwargs["control_period_s"])))
    return simulate_batch(specs, trace_every=every)


def compute(directory: Path, sweep: Sweep, base: dict, *, chunk_size: int = 256, progress=None,
            scheduler: str | None = None) -> int:
    """Simulate every chunk not yet in ``directory/chunks``; returns how many runs it simulated.

    With ``scheduler`` (a Dask scheduler address) the chunks run on that cluster's workers
    (each needs ddmr installed); results come back here and are written as they complete.
    A resumed sweep must use the chunk size it started with (chunk files are named by
    their first run)."""
    n = _n_runs(sweep, draw(sweep))
    todo = _todo(directory, sweep, n, chunk_size)
    sweep_json = sweep.model_dump_json()
    jobs = [(loop, start, min(n, start + chunk_size)) for loop, start in todo]
    done = 0

    def store(loop, start, stop, res):
        nonlocal done
        atomic_file(_chunk_path(directory, loop, start), lambda p: _save_npz(p, res))
        done += stop - start
        if progress is not None:
            progress(stop - start)

    if scheduler is None:
        for loop, start, stop in jobs:
            store(loop, start, stop, compute_chunk(sweep_json, base, loop, start, stop))
        return done
    from dask.distributed import Client, as_completed
    with Client(scheduler) as client:
        futures = {client.submit(compute_chunk, sweep_json, base, loop, start, stop, pure=False):
                   (loop, start, stop) for loop, start, stop in jobs}
        for future in as_completed(futures):
            store(*futures[future], future.result())
    return done


def assemble(directory: Path, sweep: Sweep) -> dict:
    """Gather the chunks into runs.csv (and .parquet), summary.json and figures; returns the summary."""
    draws = draw(sweep)
    n = _n_runs(sweep, draws)
    per_loop = {}
    for loop in sweep.controllers:
        files = sorted((directory / "chunks").glob(f"{loop}_*.npz"))
        parts = [dict(np.load(f)) for f in files]
        per_loop[loop] = {k: np.concatenate([p[k] for p in parts])
                          for k in (*METRIC_KEYS, "ok", "position_error_trace")}
        per_loop[loop]["trace_t_s"] = parts[0]["trace_t_s"]
        if per_loop[loop]["ok"].shape[0] != n:
            raise RuntimeError(f"{directory}: {loop} has {per_loop[loop]['ok'].shape[0]} of {n} runs; "
                               "run `ddmr sweep --resume` to finish it.")
    columns = ["run", "controller", *draws, "ok", *METRIC_KEYS]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for loop, m in per_loop.items():
        for i in range(n):
            w.writerow([i, loop, *(draws[k][i] for k in draws), bool(m["ok"][i]),
                        *("" if np.isnan(m[k][i]) else format(float(m[k][i]), ".17g") for k in METRIC_KEYS)])
    atomic_file(directory / "runs.csv", lambda p: p.write_text(buf.getvalue()))
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
        table = {"run": np.tile(np.arange(n), len(per_loop)),
                 "controller": [loop for loop in per_loop for _ in range(n)]}
        for k in draws:
            table[k] = [v for _ in per_loop for v in draws[k]]
        table["ok"] = np.concatenate([m["ok"] for m in per_loop.values()])
        for k in METRIC_KEYS:
            table[k] = np.concatenate([m[k] for m in per_loop.values()])
        atomic_file(directory / "runs.parquet", lambda p: pq.write_table(pa.table(table), p))
    except ImportError:
        pass
    summary = {loop: _summary(m) for loop, m in per_loop.items()}
    atomic_file(directory / "summary.json", lambda p: p.write_text(json.dumps(summary, indent=2) + "\n"))
    _figures(directory / "figures", per_loop, sweep, draws)
    meta = dict(ddmr_version=__version__, status="complete", runs=n, controllers=list(per_loop),
                seed=sweep.seed, finished_utc=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
    atomic_file(directory / "metadata.json", lambda p: p.write_text(json.dumps(meta, indent=2) + "\n"))
    return summary


def _summary(m: dict) -> dict:
    out = {"runs": int(m["ok"].shape[0]), "diverged_fraction": float(1.0 - m["ok"].mean()),
           "captured_fraction": float(np.mean(np.isfinite(m["capture_time_s"])))}
    for k in METRIC_KEYS:
        x = m[k][np.isfinite(m[k])]
        out[k] = None if x.size == 0 else dict(
            mean=float(x.mean()), p5=float(np.percentile(x, 5)), p50=float(np.percentile(x, 50)),
            p95=float(np.percentile(x, 95)), n=int(x.size))
    return out


def _figures(directory: Path, per_loop: dict, sweep: Sweep, draws: dict) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from .metrics import METRIC_UNITS
    directory.mkdir(exist_ok=True)
    for key in KEY_METRICS:
        fig, ax = plt.subplots(figsize=(7.0, 3.6))
        every = np.concatenate([m[key][np.isfinite(m[key])] for m in per_loop.values()])
        bins = np.histogram_bin_edges(every, bins=40) if every.size else 40
        for loop, m in per_loop.items():
            x = m[key][np.isfinite(m[key])]
            if x.size:
                ax.hist(x, bins=bins, alpha=0.6, label=f"KBBC + {loop.upper()} ({x.size} runs)")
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
        fig.savefig(directory / f"dist_{key}.png", dpi=110)
        plt.close(fig)
    # the p5-p95 envelope of the position error over time
    fig, ax = plt.subplots(figsize=(8.0, 3.8))
    for loop, m in per_loop.items():
        tr, t = m["position_error_trace"], m["trace_t_s"]
        with np.errstate(all="ignore"):
            p5, p50, p95 = (np.nanpercentile(tr, q, axis=0) for q in (5, 50, 95))
        line, = ax.semilogy(t, np.maximum(p50, 1e-7), label=f"KBBC + {loop.upper()}, median")
        ax.fill_between(t, np.maximum(p5, 1e-7), np.maximum(p95, 1e-7), color=line.get_color(), alpha=0.25,
                        label=f"KBBC + {loop.upper()}, p5-p95")
    ax.axhline(0.05, color="0.3", ls="--", lw=0.8, label="capture radius 5 cm")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("position error [m]")
    ax.set_title(f"Position error over {tr.shape[0]} runs: median and p5-p95 band, per controller")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(directory / "envelope_position_error.png", dpi=110)
    plt.close(fig)
    # each key metric against each swept parameter
    from ..sweep.spec import Fixed, Seed
    swept = [k for k, d in sweep.parameters.items() if not isinstance(d, (Fixed, Seed))
             and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in draws[k])]
    for i, key in enumerate(swept):
        fig, axes = plt.subplots(1, 2, figsize=(10.0, 3.6))
        for ax, metric in zip(axes, ("max_position_error_after_10s_m", "e_y_rms")):
            for loop, m in per_loop.items():
                ax.plot(draws[key], m[metric], ".", ms=3, alpha=0.6, label=f"KBBC + {loop.upper()}")
            ax.set_xlabel(key)
            ax.set_ylabel(f"{metric} [{METRIC_UNITS.get(metric, '-')}]")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
        fig.suptitle(f"Metrics against {key}, per controller")
        fig.tight_layout()
        fig.savefig(directory / f"vs_{i:02d}_{re.sub(r'[^A-Za-z0-9_]+', '_', key).strip('_')}.png", dpi=110)
        plt.close(fig)


def summary_table(summary: dict) -> str:
    lines = [f"{'controller':>10}  {'runs':>6}  {'captured':>8}  {'diverged':>8}  "
             f"{'max err>10s p50 [m]':>20}  {'p95 [m]':>10}"]
    for loop, s in summary.items():
        e = s["max_position_error_after_10s_m"] or {}
        lines.append(f"{loop:>10}  {s['runs']:>6}  {s['captured_fraction']:>8.3f}  {s['diverged_fraction']:>8.3f}  "
                     f"{e.get('p50', float('nan')):>20.4g}  {e.get('p95', float('nan')):>10.4g}")
    return "\n".join(lines)
