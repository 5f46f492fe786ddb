"""Running one scenario into a results directory, atomically.

The directory is written under a temporary name beside its destination and renamed into
place when complete, so an interrupted run leaves nothing that looks complete. A run that
diverges still gets its directory, with ``status: "diverged"`` and the reason in
``metadata.json``.
"""

from __future__ import annotations

import csv
import io
import json
import platform
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import tomli_w

from .. import __version__
from ..model.params import MOTOR_ASSUMPTION_NOTE
from ..scenario.build import build
from ..scenario.model import FIGURES, Scenario
from ..sim.result import SimResult
from .outputs import Target, output_directory
from .metrics import run_metrics
from .plots import run_figures


def resolved_toml(scenario: Scenario) -> str:
    """The scenario with every default filled in, as TOML (waypoints inline, so it stands alone)."""
    data = scenario.model_dump(mode="json", exclude_none=True)
    if data["trajectory"]["kind"] == "waypoints":
        data["trajectory"].pop("file", None)
    return tomli_w.dumps(data)


def divergence_reason(result: SimResult) -> str:
    t = result.diverged_at_s
    state = ", ".join(f"{k}={result[k][-1]:.6g}" for k in result.meta["plant"].state_labels)
    return f"diverged at t = {t:.6g} s: {state}"


def write_timeseries(result: SimResult, signals, directory: Path, parquet: bool) -> list[str]:
    names = list(result.signals) if signals == "all" else ["t"] + [s for s in signals if s != "t"]
    names = [n for n in names if n in result.signals]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(names)
    cols = [result[n] for n in names]
    for row in zip(*cols):
        w.writerow([format(float(v), ".17g") for v in row])
    (directory / "timeseries.csv").write_text(buf.getvalue())
    written = ["timeseries.csv"]
    if parquet:
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            return written
        pq.write_table(pa.table({n: np.asarray(result[n]) for n in names}), directory / "timeseries.parquet")
        written.append("timeseries.parquet")
    return written


def run_scenario(scenario: Scenario, out_dir: Path | str, *, formats: tuple[str, ...] = ("png",),
                 force: bool = False) -> tuple[SimResult, dict, dict, Target]:
    """Simulate ``scenario`` and write the results directory ``out_dir``.

    ``formats``: the file formats of the figures (``"png"``, ``"pdf"``). ``out_dir`` is
    claimed before the simulation (:func:`ddmr.analysis.outputs.output_directory`: an
    existing results directory is replaced only with ``force``). Returns (result,
    metrics, metadata, the written target).
    """
    spec = build(scenario)
    with output_directory(out_dir, kind="run", force=force) as target:
        wall = time.perf_counter()
        result = spec.simulate()
        wall = time.perf_counter() - wall
        metrics, meta = write_run(target.tmp, scenario, result, wall_time_s=wall, formats=formats)
    return result, metrics, meta, target


def write_run(directory: Path, scenario: Scenario, result: SimResult, *, wall_time_s: float,
              formats: tuple[str, ...] = ("png",)) -> tuple[dict, dict]:
    """Write the files of a results directory for ``result`` into the existing ``directory``
    (scenario.toml, timeseries, metrics.json, figures/, metadata.json); returns (metrics, metadata)."""
    metrics = run_metrics(result) if len(result.t_s) > 1 else {}
    meta = dict(ddmr_version=__version__, scenario=scenario.name, seed=scenario.simulation.seed,
                status="ok" if result.ok else "diverged",
                reason=None if result.ok else divergence_reason(result),
                diverged_at_s=result.diverged_at_s, samples=int(len(result.t_s)),
                t_end_s=float(result.t_s[-1]),
                wall_time_s=wall_time_s, created_utc=datetime.now(timezone.utc).isoformat(timespec="seconds"),
                python=platform.python_version(), assumptions=[MOTOR_ASSUMPTION_NOTE])
    tmp = Path(directory)
    (tmp / "scenario.toml").write_text(resolved_toml(scenario))
    files = ["scenario.toml"]
    files += write_timeseries(result, scenario.output.signals, tmp, scenario.output.parquet)
    (tmp / "metrics.json").write_text(json.dumps(dict(status=meta["status"], **metrics), indent=2) + "\n")
    files.append("metrics.json")
    which = FIGURES if scenario.output.figures is True else (scenario.output.figures or [])
    if which and len(result.t_s) > 1:
        title = ", ".join(filter(None, [scenario.name, f"KBBC + {result.meta['controller'].name.upper()}"]))
        figs = run_figures(result, tmp / "figures", which, title=title, formats=formats,
                           note=f"ddmr {__version__}. {MOTOR_ASSUMPTION_NOTE}")
        files += [f"figures/{p.name}" for p in figs]
    meta["files"] = files + ["metadata.json"]
    (tmp / "metadata.json").write_text(json.dumps(meta, indent=2) + "\n")
    return metrics, meta


def summary_table(metrics: dict, meta: dict) -> str:
    keys = [("e_x_rms", "e_x rms [m]"), ("e_y_rms", "e_y rms [m]"), ("e_theta_rms", "e_theta rms [rad]"),
            ("max_position_error_after_10s_m", "max position error after 10 s [m]"),
            ("capture_time_s", "capture time (< 5 cm for good) [s]"),
            ("tau_R_peak_nm", "peak tau_R [N m]"), ("tau_L_peak_nm", "peak tau_L [N m]"),
            ("electrical_energy_j", "electrical energy [J]"),
            ("supply_saturated_fraction", "fraction of samples at the supply limit")]
    width = max(len(h) for _, h in keys)
    lines = [f"{'status'.ljust(width)}  {meta['status']}"]
    for k, h in keys:
        v = metrics.get(k)
        lines.append(f"{h.ljust(width)}  {'-' if v is None else format(v, '.5g')}")
    return "\n".join(lines)
