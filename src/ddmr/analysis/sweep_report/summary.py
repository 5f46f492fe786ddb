"""A sweep's tables: runs.csv and runs.parquet (written in blocks of rows), each
controller's summary (summary.json) and the summary as a text table."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from ...sim.batch import METRIC_KEYS
from ...sweep.spec import Column

_CSV_BLOCK = 65_536          # rows formatted at a time


def write_runs_csv(path: Path, per_loop: dict, columns: dict[str, Column], n: int) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["run", "controller", *columns, "ok", *METRIC_KEYS])
        for loop, m in per_loop.items():
            for lo in range(0, n, _CSV_BLOCK):
                hi = min(n, lo + _CSV_BLOCK)
                drawn = [c.take(lo, hi) for c in columns.values()]
                metrics = [m[k][lo:hi].tolist() for k in METRIC_KEYS]
                ok = m["ok"][lo:hi].tolist()
                w.writerows([i, loop, *(d[j] for d in drawn), ok[j],
                             *("" if x[j] != x[j] else format(x[j], ".17g") for x in metrics)]
                            for j, i in enumerate(range(lo, hi)))


def write_runs_parquet(path: Path, per_loop: dict, columns: dict[str, Column], n: int) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    def typed(col: Column):
        """A column's Arrow type; values Arrow cannot hold as one type are written as text."""
        if col.values is None:
            return None, False
        try:
            return pa.array(list(col.values)).type, False
        except (pa.ArrowInvalid, pa.ArrowTypeError, pa.ArrowNotImplementedError, OverflowError):
            return pa.string(), True

    types = {k: typed(c) for k, c in columns.items()}
    writer = None
    try:
        for loop, m in per_loop.items():
            for lo in range(0, max(n, 1), _CSV_BLOCK):
                hi = min(n, lo + _CSV_BLOCK)
                table = {"run": pa.array(np.arange(lo, hi)), "controller": pa.array([loop] * (hi - lo))}
                for k, c in columns.items():
                    t, as_text = types[k]
                    if t is None:
                        table[k] = pa.array(c.data[lo:hi])
                    else:
                        vals = c.take(lo, hi)
                        if as_text:
                            vals = [v if isinstance(v, str) else json.dumps(v) for v in vals]
                        table[k] = pa.array(vals, type=t)
                table["ok"] = pa.array(m["ok"][lo:hi])
                for k in METRIC_KEYS:
                    table[k] = pa.array(m[k][lo:hi])
                t = pa.table(table)
                if writer is None:
                    writer = pq.ParquetWriter(path, t.schema)
                writer.write_table(t)
    finally:
        if writer is not None:
            writer.close()


def path_end_times(resolved: dict, columns: dict[str, Column], n: int) -> np.ndarray:
    """(n,) when each run's reference stops at the end of its path [s]; inf for a path that
    never ends (only ``kind = "waypoints"`` ends). A drawn trajectory key gives each distinct
    drawn path its own end."""
    from pydantic import TypeAdapter

    from ...scenario.keys import parse_key, set_key
    from ...scenario.model import Trajectory
    adapter = TypeAdapter(Trajectory)
    base = resolved.get("trajectory") or {"kind": "sine_then_line"}
    drawn = {k: c for k, c in columns.items() if k.startswith("trajectory.")}
    if not drawn and base.get("kind") != "waypoints":
        return np.full(n, np.inf)
    parts = {k: parse_key(k) for k in drawn}
    cache: dict[str, float] = {}
    out = np.empty(n)
    for lo in range(0, n, _CSV_BLOCK):
        hi = min(n, lo + _CSV_BLOCK)
        taken = {k: c.take(lo, hi) for k, c in drawn.items()}
        for j in range(hi - lo):
            values = [taken[k][j] for k in drawn]
            key = json.dumps(values)
            if key not in cache:
                doc = {"trajectory": json.loads(json.dumps(base))}
                for k, v in zip(drawn, values):
                    set_key(doc, parts[k], v)
                try:
                    end = getattr(adapter.validate_python(doc["trajectory"]), "end_time_s", None)
                    cache[key] = math.inf if end is None else float(end())
                except ValueError:            # a draw the sweep's check refused: it did not run
                    cache[key] = math.inf
            out[lo + j] = cache[key]
    return out


def controller_summary(m: dict, path_end_s=np.inf) -> dict:
    """A controller's summary; a run counts as captured only if its capture came while the
    reference still moved (before ``path_end_s``, each run's path end [s]): one captured only
    after its path ended, parked, is ``captured_at_rest_fraction``."""
    capture = m["capture_time_s"]
    at_rest = np.isfinite(capture) & (capture >= path_end_s)
    out = {"runs": int(m["ok"].shape[0]), "diverged_fraction": float(1.0 - m["ok"].mean()),
           "captured_fraction": float(np.mean(np.isfinite(capture) & ~at_rest)),
           "captured_at_rest_fraction": float(np.mean(at_rest))}
    for k in METRIC_KEYS:           # over the runs that completed (one that diverged has its metrics up to then)
        x = m[k][m["ok"] & np.isfinite(m[k])]
        out[k] = None if x.size == 0 else dict(
            mean=float(x.mean()), p5=float(np.percentile(x, 5)), p50=float(np.percentile(x, 50)),
            p95=float(np.percentile(x, 95)), n=int(x.size))
    return out


def summary_table(summary: dict) -> str:
    """The summary as a text table, one row per controller, every column right-aligned to
    its widest cell (a long loop name such as ``computed_torque`` or ``FILE.py:CLASS`` too).
    "captured" counts captures while the reference moved; "at rest" those only after the
    path's end."""
    head = ["controller", "runs", "captured", "at rest", "diverged", "max err late p50 [m]", "p95 [m]"]
    rows = []
    for loop, s in summary.items():
        e = s["max_position_error_late_m"] or {}
        rows.append([loop, f"{s['runs']}", f"{s['captured_fraction']:.3f}",
                     f"{s.get('captured_at_rest_fraction', 0.0):.3f}", f"{s['diverged_fraction']:.3f}",
                     f"{e.get('p50', float('nan')):.4g}", f"{e.get('p95', float('nan')):.4g}"])
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    return "\n".join("  ".join(cell.rjust(w) for cell, w in zip(r, widths)) for r in [head, *rows])
