"""Assembling a sweep: its chunks gathered into the tables, the summary and the figures,
and ``metadata.json`` written last."""

from __future__ import annotations

import json
import time
import zipfile
from pathlib import Path

import numpy as np

from ... import __version__
from ...control.protocol import loop_title
from ...sim.batch import METRIC_KEYS
from ...sweep.budget import ENVELOPE_RUNS, ENVELOPE_VALUES
from ..outputs import atomic_file
from .figures import draw_figures, subset
from .store import SweepError, SweepState
from .summary import controller_summary, path_end_times, write_runs_csv, write_runs_parquet

# ---------------------------------------------------------------------------- assembling

def chunk_files(state: SweepState, loop: str) -> list[tuple[int, int, Path]]:
    """The verified (or just written) chunk files of ``loop``, in order: (start, stop, path)."""
    out = []
    for _, start, stop in [c for c in state.chunks() if c[0] == loop]:
        path = state.paths.get((loop, start))
        if path is None or not path.is_file():
            raise SweepError(f"{state.shown}: the chunk of runs {start}-{stop - 1} of {loop} is missing; "
                             f"run ddmr sweep --resume {state.shown} to simulate it")
        out.append((start, stop, path))
    return out


def _load(path: Path, keys, shown: str) -> dict:
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in keys}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise SweepError(f"{shown}/chunks/{path.name}: damaged ({type(exc).__name__}); run ddmr sweep "
                         f"--resume {shown} to simulate it again") from None


def envelope_runs(n: int, state: SweepState) -> int:
    """How many runs per controller the envelope figure is computed from: all, up to
    :data:`ENVELOPE_RUNS`, and fewer for long traces (at most :data:`ENVELOPE_VALUES` samples)."""
    samples = 0
    for loop in state.sweep.controllers[:1]:
        for _, _, path in chunk_files(state, loop)[:1]:
            samples = _load(path, ("trace_t_s",), state.shown)["trace_t_s"].shape[0]
    return max(1, min(n, ENVELOPE_RUNS, ENVELOPE_VALUES // max(samples, 1)))


def assemble(state: SweepState) -> dict:
    """Gather the chunks into runs.csv (and .parquet), summary.json and figures; returns the summary.

    Memory: the metrics of every run (one float per metric and run), and the position-error
    traces of at most :data:`ENVELOPE_RUNS` runs per controller; runs.csv and runs.parquet
    are written in blocks of rows."""
    sweep, n, columns = state.sweep, state.n, state.columns
    directory = state.directory
    per_loop, files = {}, {}
    for loop in sweep.controllers:
        files[loop] = chunk_files(state, loop)
        parts = [_load(p, (*METRIC_KEYS, "ok"), state.shown) for _, _, p in files[loop]]
        per_loop[loop] = {k: np.concatenate([p[k] for p in parts]) for k in (*METRIC_KEYS, "ok")}
    atomic_file(directory / "runs.csv", lambda p: write_runs_csv(p, per_loop, columns, n), root=directory)
    atomic_file(directory / "runs.parquet", lambda p: write_runs_parquet(p, per_loop, columns, n), root=directory)
    ends = path_end_times(state.resolved, columns, n)
    summary = {loop: controller_summary(m, ends) for loop, m in per_loop.items()}
    atomic_file(directory / "summary.json", lambda p: p.write_text(json.dumps(summary, indent=2) + "\n"), root=directory)
    pick = subset(n, envelope_runs(n, state))
    traces = {loop: read_traces(files[loop], pick, state.shown) for loop in sweep.controllers}
    law = loop_title((state.resolved.get("controller") or {}).get("tracking", "kbbc"))
    draw_figures(directory / "figures", per_loop, traces, sweep, columns, n, law)
    meta = dict(ddmr_version=__version__, status="complete", runs=n, controllers=list(per_loop),
                seed=sweep.seed, chunk_size=state.chunk_size, fingerprint=state.fingerprint,
                finished_utc=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
    atomic_file(directory / "metadata.json", lambda p: p.write_text(json.dumps(meta, indent=2) + "\n"), root=directory)
    return summary


def read_traces(files, pick: np.ndarray, shown: str) -> tuple[np.ndarray, np.ndarray]:
    """The position-error traces of runs ``pick`` (NaN-padded to the longest) and the times
    of the longest."""
    rows, t = [], np.zeros(0)
    for start, stop, path in files:
        sel = pick[(pick >= start) & (pick < stop)] - start
        if sel.size == 0:
            continue
        z = _load(path, ("position_error_trace", "trace_t_s"), shown)
        rows.append(z["position_error_trace"][sel])
        if z["trace_t_s"].shape[0] > t.shape[0]:
            t = z["trace_t_s"]
    out = np.full((sum(r.shape[0] for r in rows), t.shape[0]), np.nan)
    i = 0
    for r in rows:
        out[i:i + r.shape[0], :r.shape[1]] = r
        i += r.shape[0]
    return out, t
