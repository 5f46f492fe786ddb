"""Running one scenario into a results directory, atomically.

The directory is written under a temporary name beside its destination and renamed into
place when complete, so an interrupted run leaves nothing that looks complete. A run that
diverges still gets its directory, with ``status: "diverged"`` and the reason in
``metadata.json``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import platform
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import tomli_w

from .. import __version__
from ..scenario.build import build
from ..scenario.checks import actuator_provenance, provenance_note, resolved_substeps, run_warnings
from ..scenario.model import FIGURES, Scenario
from ..sim.engine import SIGNAL_UNITS
from ..sim.result import SimResult
from .outputs import Target, free_bytes, output_directory
from .metrics import MetricSettings, run_metrics
from .plots import run_figures


def resolved_doc(scenario: Scenario) -> dict:
    """The scenario with every default filled in, as a document (waypoints inline, so it stands alone)."""
    data = scenario.model_dump(mode="json", exclude_none=True)
    if data["trajectory"]["kind"] == "waypoints":
        data["trajectory"].pop("file", None)
    return data


def resolved_toml(scenario: Scenario) -> str:
    """:func:`resolved_doc` as TOML: a results directory's ``scenario.toml``."""
    return tomli_w.dumps(resolved_doc(scenario))


def divergence_reason(result: SimResult) -> str:
    t = result.diverged_at_s
    state = ", ".join(f"{k}={result[k][-1]:.6g}" for k in result.meta["plant"].state_labels)
    return f"diverged at t = {t:.6g} s: {state}"


_BLOCK_ROWS = 200_000       # rows converted and written at a time


def _names(result: SimResult, signals) -> list[str]:
    names = list(result.signals) if signals == "all" else ["t"] + [s for s in signals if s != "t"]
    return [n for n in names if n in result.signals]


def timeseries_schema(names, scenario_name: str = ""):
    """The Arrow schema of a run's time series: one float64 column per signal, its unit
    (:data:`ddmr.sim.engine.SIGNAL_UNITS`) in the field's metadata (``unit``), ddmr's
    version and the scenario's name in the schema's."""
    import pyarrow as pa
    return pa.schema([pa.field(n, pa.float64(), metadata={"unit": SIGNAL_UNITS.get(n, "")}) for n in names],
                     metadata={"ddmr_version": __version__, "scenario": scenario_name})


def write_timeseries(result: SimResult, signals, directory: Path, *, parquet: bool = True, csv: bool = False,
                     scenario_name: str = "", progress=None) -> list[str]:
    """Write ``timeseries.parquet`` (with ``parquet``) and ``timeseries.csv`` (with ``csv``),
    both exact: float64 columns in the parquet, and in the CSV each float's shortest text
    that reads back to the same bits (Arrow's writer); returns their names.

    Both are written block by block, so no text or table copy of the whole run is ever
    held; ``progress(rows_done, rows_total)`` is called after each block.
    """
    import pyarrow as pa
    import pyarrow.csv as pa_csv
    import pyarrow.parquet as pq

    names = _names(result, signals)
    cols = [np.asarray(result[n], dtype=float) for n in names]
    n = len(result.t_s)
    tick = progress or (lambda done, total: None)
    schema = timeseries_schema(names, scenario_name)
    with contextlib.ExitStack() as stack:
        writers = []
        if parquet:
            writers.append(stack.enter_context(pq.ParquetWriter(directory / "timeseries.parquet", schema)))
        if csv:
            fh = stack.enter_context(open(directory / "timeseries.csv", "wb"))
            fh.write((",".join(names) + "\n").encode())
            writers.append(stack.enter_context(pa_csv.CSVWriter(
                fh, schema, write_options=pa_csv.WriteOptions(include_header=False, quoting_style="none"))))
        for start in range(0, max(n, 1), _BLOCK_ROWS):
            table = pa.table({name: c[start:start + _BLOCK_ROWS] for name, c in zip(names, cols)}, schema=schema)
            for w in writers:
                w.write_table(table)
            tick(min(n, start + _BLOCK_ROWS), n)
    return [f for f, on in (("timeseries.parquet", parquet), ("timeseries.csv", csv)) if on]


def max_run_memory_bytes() -> int:
    """The most memory one run may plan to use [bytes]: half the machine's, at most 8 GiB."""
    try:
        physical = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        physical = 16 * 2**30
    return int(min(8 * 2**30, physical // 2))


@dataclasses.dataclass(frozen=True)
class RunEstimate:
    """What a run will take, before it runs: ``samples`` logged, peak ``memory_bytes`` and
    ``output_bytes`` on disk (the time series; figures are small)."""

    samples: int
    memory_bytes: int
    output_bytes: int

    def describe(self) -> str:
        return (f"{self.samples:,} samples: about {_gb(self.memory_bytes)} of memory and "
                f"{_gb(self.output_bytes)} of time series")


def _gb(n: float) -> str:
    return f"{n / 1e9:.2g} GB" if n >= 1e8 else f"{n / 1e6:.2g} MB"


# Peak memory per logged sample, in 8-byte values: the kernel's log, its column copy with
# the derived signals, the noise, the metric temporaries and the writers' blocks (about 60
# values), and the reference with its temporaries while it is sampled (about 7 values per
# reference row: one row per sample, or one per half integrator step in continuous mode).
# Measured on this project's 2-core machine (36 signals, Parquet written by Arrow): 450-530
# B/sample sampled, 920 B/sample continuous (4 substeps), over a base of 240 MB (470 MB on a
# first run, while LLVM compiles the kernels); the constants below are above those
# (tests/analysis/test_run_bounds.py).
_SAMPLE_VALUES = 70
_REF_ROW_VALUES = 9
_BASE_MEMORY = 520 * 2**20          # the interpreter, numpy, numba, and compiling the kernels
_CSV_BYTES_PER_VALUE = 22.0         # the shortest exact text of a float and its comma (20.7 measured)
_PARQUET_BYTES_PER_VALUE = 8.2      # a float64 uncompressed and its share of the metadata (4.6-6.8 measured)


def estimate_run(scenario: Scenario) -> RunEstimate:
    """:class:`RunEstimate` of ``scenario`` (from its duration, period, mode and outputs)."""
    sim = scenario.simulation
    samples = int(round(sim.duration_s / sim.control_period_s)) + 1
    ref_rows = 2 * resolved_substeps(scenario) if sim.mode == "continuous" else 1
    memory = 8 * samples * (_SAMPLE_VALUES + ref_rows * _REF_ROW_VALUES) + _BASE_MEMORY
    signals = scenario.output.signals
    columns = len(SIGNAL_UNITS) if signals == "all" else len(set(signals) | {"t"})
    per_value = ((_CSV_BYTES_PER_VALUE if scenario.output.csv else 0.0)
                 + (_PARQUET_BYTES_PER_VALUE if scenario.output.parquet else 0.0))
    return RunEstimate(samples, int(memory), int(samples * columns * per_value))


def check_run_fits(scenario: Scenario, out_dir: Path | str) -> RunEstimate:
    """Raise :class:`ValueError` (one line with the estimate) if ``scenario`` would need more
    memory than :func:`max_run_memory_bytes` or more disk than is free where ``out_dir`` goes."""
    est = estimate_run(scenario)
    sim = scenario.simulation
    limit = max_run_memory_bytes()
    fix = "shorten simulation.duration_s or lengthen simulation.control_period_s"
    if est.memory_bytes > limit:
        raise ValueError(f"simulation.duration_s: {sim.duration_s:g} s at {sim.control_period_s:g} s per "
                         f"sample is {est.describe()}, more than the limit of {_gb(limit)} of memory "
                         f"(half this machine's, at most 8.6 GB); {fix}")
    free = free_bytes(out_dir)
    if free is not None and est.output_bytes > free:
        raise ValueError(f"simulation.duration_s: {sim.duration_s:g} s at {sim.control_period_s:g} s per "
                         f"sample is {est.describe()}, more than the {_gb(free)} free where {out_dir} goes; "
                         f"{fix}, or keep fewer output.signals{', or set output.csv = false' if scenario.output.csv else ''}")
    return est


def run_scenario(scenario: Scenario, out_dir: Path | str, *, formats: tuple[str, ...] = ("png",),
                 force: bool = False, progress=None) -> tuple[SimResult, dict, dict, Target]:
    """Simulate ``scenario`` and write the results directory ``out_dir``.

    ``formats``: the file formats of the figures (``"png"``, ``"pdf"``). The run's needs
    are checked first (:func:`check_run_fits`), then ``out_dir`` is claimed
    (:func:`ddmr.analysis.outputs.output_directory`: an existing results directory is
    replaced only with ``force``), all before the simulation. ``progress(stage, done,
    total)`` is told how far each stage is (simulating, writing, drawing). Returns
    (result, metrics, metadata, the written target).
    """
    check_run_fits(scenario, out_dir)
    spec = build(scenario)
    tick = progress or (lambda stage, done, total: None)
    with output_directory(out_dir, kind="run", force=force) as target:
        wall = time.perf_counter()
        result = spec.simulate(progress=None if progress is None else
                               (lambda done, total: tick("simulating (samples)", done, total)))
        wall = time.perf_counter() - wall
        metrics, meta = write_run(target.tmp, scenario, result, wall_time_s=wall, formats=formats,
                                  progress=tick)
    return result, metrics, meta, target


def write_run(directory: Path, scenario: Scenario, result: SimResult, *, wall_time_s: float,
              formats: tuple[str, ...] = ("png",), progress=None) -> tuple[dict, dict]:
    """Write the files of a results directory for ``result`` into the existing ``directory``
    (scenario.toml, timeseries, metrics.json, figures/, metadata.json); returns (metrics, metadata).

    ``progress(stage, done, total)`` is told how far the writing and the drawing are."""
    tick = progress or (lambda stage, done, total: None)
    metrics = run_metrics(result, MetricSettings(**scenario.metrics.model_dump())) if len(result.t_s) > 1 else {}
    meta = dict(ddmr_version=__version__, scenario=scenario.name, seed=scenario.simulation.seed,
                status="ok" if result.ok else "diverged",
                reason=None if result.ok else divergence_reason(result),
                diverged_at_s=result.diverged_at_s, samples=int(len(result.t_s)),
                t_end_s=float(result.t_s[-1]),
                wall_time_s=wall_time_s, created_utc=datetime.now(timezone.utc).isoformat(timespec="seconds"),
                python=platform.python_version())
    # provenance: the actuator's parameters, which the scenario set and which are ddmr's
    # (assumed) defaults; the integrator steps as set ("auto") and as used
    provenance = actuator_provenance(scenario)
    meta.update(metric_settings=scenario.metrics.model_dump(),
                substeps=scenario.simulation.substeps, substeps_used=int(result.meta["substeps"]),
                actuator_parameters=provenance, assumptions=[provenance_note(provenance)],
                warnings=run_warnings(scenario, metrics, diverged=not result.ok))
    if result.meta.get("backend") is not None:         # a plant stepped in Python (MuJoCo): how far it slipped
        meta["backend"] = dict(result.meta["backend"])
    if result.meta.get("planner") is not None:          # a tracking law solved in Python (NMPC): its solves
        meta["planner"] = dict(result.meta["planner"])
        meta["warnings"] += planner_warnings(result)
    tmp = Path(directory)
    (tmp / "scenario.toml").write_text(resolved_toml(scenario))
    files = ["scenario.toml"]
    files += write_timeseries(result, scenario.output.signals, tmp, parquet=scenario.output.parquet,
                              csv=scenario.output.csv, scenario_name=scenario.name,
                              progress=lambda done, total: tick("writing the time series (rows)", done, total))
    (tmp / "metrics.json").write_text(json.dumps(dict(status=meta["status"], **metrics), indent=2) + "\n")
    files.append("metrics.json")
    which = FIGURES if scenario.output.figures is True else (scenario.output.figures or [])
    if which and len(result.t_s) > 1:
        from ..control.protocol import loop_title
        title = ", ".join(filter(None, [scenario.name, f"{loop_title(result.meta['controller'].kinematic.name)} + {loop_title(result.meta['controller'].name)}"]))
        figs = run_figures(result, tmp / "figures", which, title=title, formats=formats,
                           note=f"ddmr {__version__}. {provenance_note(provenance, short=True)}",
                           progress=lambda done, total: tick("drawing the figures", done, total))
        files += [f"figures/{p.name}" for p in figs]
    meta["files"] = files + ["metadata.json"]
    (tmp / "metadata.json").write_text(json.dumps(meta, indent=2) + "\n")
    return metrics, meta


def planner_warnings(result: SimResult) -> list[str]:
    """The warning of a run whose planner (NMPC) failed to solve at some of its samples."""
    p = result.meta.get("planner")
    if p is None or not p["failures"]:
        return []
    return [f"{p['failures']} of {p['solves']} NMPC solves did not converge (the last plan was kept, shifted): "
            "raise controller.nmpc.max_iterations, or loosen its limits"]


def summary_table(metrics: dict, meta: dict) -> str:
    windows = meta.get("metric_settings") or {"late_after_s": 10.0, "capture_radius_m": 0.05}
    keys = [("e_x_rms", "e_x rms [m]"), ("e_y_rms", "e_y rms [m]"), ("e_theta_rms", "e_theta rms [rad]"),
            ("max_position_error_late_m", f"max position error after {windows['late_after_s']:g} s [m]"),
            ("capture_time_s", f"capture time (< {100 * windows['capture_radius_m']:g} cm for good) [s]"),
            ("tau_R_peak_nm", "peak tau_R [N m]"), ("tau_L_peak_nm", "peak tau_L [N m]"),
            ("electrical_energy_j", "electrical energy [J]"),
            ("supply_saturated_fraction", "fraction of samples at the supply limit"),
            ("command_limited_fraction", "fraction of samples in the command limiter")]
    width = max(len(h) for _, h in keys)
    lines = [f"{'status'.ljust(width)}  {meta['status']}"]
    for k, h in keys:
        v = metrics.get(k)
        lines.append(f"{h.ljust(width)}  {'-' if v is None else format(v, '.5g')}")
    if meta.get("substeps_used") is not None:
        how = " (auto)" if meta.get("substeps") == "auto" else ""
        lines.append(f"{'integrator steps per control period'.ljust(width)}  {meta['substeps_used']}{how}")
    if meta.get("planner") is not None:
        p = meta["planner"]
        lines.append(f"{'NMPC solve time, mean / p95 / max [ms]'.ljust(width)}  {1e3 * p['solve_time_mean_s']:.3g} / "
                     f"{1e3 * p['solve_time_p95_s']:.3g} / {1e3 * p['solve_time_max_s']:.3g} "
                     f"({p['solves']} solves at {p['rate_hz']:g} Hz, {p['iterations_mean']:.3g} iterations, "
                     f"{p['failures']} failed)")
    return "\n".join(lines)
