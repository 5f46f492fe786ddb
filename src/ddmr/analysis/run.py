"""Running one scenario into a results directory, atomically.

The directory is written under a temporary name beside its destination and renamed into
place when complete, so an interrupted run leaves nothing that looks complete. A run that
diverges still gets its directory, with ``status: "diverged"`` and the reason in
``metadata.json``.

Here the run's bounds (memory, disk, work, all checked before it runs) and the job itself;
the files it writes are :mod:`ddmr.analysis.run_files`'s (re-exported here).
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path

from ..scenario.build import build
from ..scenario.checks import resolved_substeps
from ..scenario.model import Scenario
from ..sim.signals import SIGNAL_UNITS
from ..sim.result import SimResult
from ..sim.windows import MetricSettings
from .outputs import Target, free_bytes, output_directory
from .run_files import (divergence_reason, names_of, planner_warnings, resolved_doc, resolved_toml,
                        timeseries_schema, write_plant_log, write_run, write_timeseries)

__all__ = ["MAX_INTEGRATOR_STEPS", "MAX_PHYSICS_STEPS", "MAX_SOLVE_STEPS", "PHYSICS_STEP_COST_S", "RunEstimate",
           "SOLVE_STEP_COST_S", "STEP_COST_S", "check_run_fits", "check_run_work", "divergence_reason",
           "estimate_run", "max_run_memory_bytes", "names_of", "planner_warnings", "resolved_doc", "resolved_toml",
           "run_scenario", "summary_table", "timeseries_schema", "write_plant_log", "write_run", "write_timeseries"]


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
    ``output_bytes`` on disk (the time series; figures are small), and its work:
    ``integrator_steps`` of the compiled plant (samples × substeps; 0 for a MuJoCo plant),
    ``solve_steps`` of a planner (NMPC: solves × horizon steps), ``physics_steps`` of a
    MuJoCo plant, and ``work_s``, the seconds they take at the measured costs below."""

    samples: int
    memory_bytes: int
    output_bytes: int
    integrator_steps: int = 0
    solve_steps: int = 0
    physics_steps: int = 0
    work_s: float = 0.0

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
# first run, while LLVM compiles the kernels); with the run's totals in the log (issue 22: 13
# columns more) 640 B/sample sampled. The constants below are above those
# (tests/analysis/test_run_bounds.py). ``output.log = "plant"`` adds its rows (FINE_LABELS, and
# their column copy) per integrator step.
_SAMPLE_VALUES = 85
_REF_ROW_VALUES = 9
_BASE_MEMORY = 520 * 2**20          # the interpreter, numpy, numba, and compiling the kernels
_CSV_BYTES_PER_VALUE = 22.0         # the shortest exact text of a float and its comma (20.7 measured)
_PARQUET_BYTES_PER_VALUE = 8.2      # a float64 uncompressed and its share of the metadata (4.6-6.8 measured)


# Work per run, bounded as its memory is: each kind of step at most about an hour of work.
# Measured on this project's 2-core machine (2026-12-22, shared by other jobs; the paper
# scenario, best of 3): one RK4 integrator step of the compiled plant 0.42 us sampled (5 s at
# substeps 100 against 4) and 2.4 us continuous (the controller at each of its 4 stages); one
# NMPC solve 0.2 to 2.7 ms per horizon step (N = 20 at 20 Hz: 7.7 ms a solve, 8 IPOPT
# iterations; N = 200 at 1 kHz: 466 ms, at its 100 iterations; issue 21 measured 212 ms at N
# = 200), about 1 ms taken; one MuJoCo step 8 to 19 us (timestep_s = 1e-6 for 0.1 s: 1.9 s;
# issue 21: 72 s for 9 ms at 1e-9), 15 us taken.
STEP_COST_S = {"sampled": 0.42e-6, "continuous": 2.4e-6}
SOLVE_STEP_COST_S = 1e-3
PHYSICS_STEP_COST_S = 15e-6
#: The most integrator steps (samples × substeps) of one run, by simulation.mode: about an hour each.
MAX_INTEGRATOR_STEPS = {"sampled": 8_000_000_000, "continuous": 1_500_000_000}
#: The most NMPC solve steps (solves × horizon_steps) of one run: about an hour.
MAX_SOLVE_STEPS = 3_000_000
#: The most MuJoCo steps (duration_s / plant.timestep_s) of one run: about an hour.
MAX_PHYSICS_STEPS = 200_000_000


def _tracking_law(scenario: Scenario):
    """The scenario's tracking law, made from its section alone (as :func:`build` makes it)."""
    c = scenario.controller
    return c.tracking_class(**c.tracking_section().model_dump())


def _work(scenario: Scenario, samples: int) -> tuple[int, int, int]:
    """(integrator steps, solve steps, physics steps) of ``scenario``'s run of ``samples``."""
    sim = scenario.simulation
    n_steps = samples - 1
    backend = scenario.plant.settings()
    integrator = 0 if backend is not None else n_steps * resolved_substeps(scenario)
    physics = 0 if backend is None else backend.physics_steps(n_steps * sim.control_period_s)
    solve = 0
    if getattr(scenario.controller.tracking_class, "solve_steps", None) is not None:     # a planner (NMPC)
        solve = _tracking_law(scenario).solve_steps(sim.control_period_s, n_steps)
    return integrator, solve, physics


def estimate_run(scenario: Scenario) -> RunEstimate:
    """:class:`RunEstimate` of ``scenario`` (from its duration, period, mode, substeps,
    tracking law, plant model and outputs)."""
    sim = scenario.simulation
    samples = int(round(sim.duration_s / sim.control_period_s)) + 1
    ref_rows = 2 * resolved_substeps(scenario) if sim.mode == "continuous" else 1
    memory = 8 * samples * (_SAMPLE_VALUES + ref_rows * _REF_ROW_VALUES) + _BASE_MEMORY
    signals = scenario.output.signals
    columns = len(SIGNAL_UNITS) if signals == "all" else len(set(signals) | {"t"})
    per_value = ((_CSV_BYTES_PER_VALUE if scenario.output.csv else 0.0)
                 + (_PARQUET_BYTES_PER_VALUE if scenario.output.parquet else 0.0))
    integrator, solve, physics = _work(scenario, samples)
    work = (integrator * STEP_COST_S[sim.mode] + solve * SOLVE_STEP_COST_S + physics * PHYSICS_STEP_COST_S)
    output = samples * columns * per_value
    if scenario.output.log == "plant":          # timeseries_plant.parquet: a row per integrator step
        from ..sim.signals import FINE_LABELS
        memory += 8 * 2 * len(FINE_LABELS) * (integrator + 1)
        output += (integrator + 1) * len(FINE_LABELS) * _PARQUET_BYTES_PER_VALUE
    return RunEstimate(samples, int(memory), int(output), integrator, solve, physics, work)


def _hours(seconds: float) -> str:
    """A duration of work, as a person reads it: ``40 s``, ``12 min``, ``5.5 h``, ``24 days``."""
    if seconds < 90:
        return f"{seconds:.2g} s"
    if seconds < 5400:
        return f"{seconds / 60:.2g} min"
    if seconds < 2 * 86400:
        return f"{seconds / 3600:.2g} h"
    return f"{seconds / 86400:.2g} days"


def check_run_work(scenario: Scenario, est: RunEstimate | None = None) -> RunEstimate:
    """Raise :class:`ValueError` (one line with the estimate) if ``scenario``'s run would take
    more integrator steps than :data:`MAX_INTEGRATOR_STEPS`, NMPC solve steps than
    :data:`MAX_SOLVE_STEPS` or MuJoCo steps than :data:`MAX_PHYSICS_STEPS`."""
    est = estimate_run(scenario) if est is None else est
    sim = scenario.simulation
    run = f"{sim.duration_s:g} s at {sim.control_period_s:g} s per sample"
    limit = MAX_INTEGRATOR_STEPS[sim.mode]
    if est.integrator_steps > limit:
        substeps = est.integrator_steps // max(1, est.samples - 1)
        how = f"{substeps} substeps" + (' ("auto")' if sim.substeps == "auto" else "")
        cost = est.integrator_steps * STEP_COST_S[sim.mode]
        raise ValueError(f"simulation.substeps: {run} and {how} is {est.integrator_steps:,} integrator steps, "
                         f"about {_hours(cost)} of work ({1e6 * STEP_COST_S[sim.mode]:g} us a step {sim.mode}), "
                         f"more than the limit of {limit:,} (about an hour); lower simulation.substeps, shorten "
                         "simulation.duration_s or lengthen simulation.control_period_s")
    if est.solve_steps > MAX_SOLVE_STEPS:
        law = _tracking_law(scenario)
        key = f"controller.{law.section_key()}"
        raise ValueError(f"{key}.horizon_steps: {law.solves(sim.control_period_s, est.samples - 1):,} solves "
                         f"({law.rate_hz:g} Hz for {sim.duration_s:g} s) of {law.horizon_steps} horizon steps is "
                         f"{est.solve_steps:,} solve steps, about {_hours(est.solve_steps * SOLVE_STEP_COST_S)} of "
                         f"work (about {1e3 * SOLVE_STEP_COST_S:g} ms a horizon step), more than the limit of "
                         f"{MAX_SOLVE_STEPS:,} (about an hour); lower {key}.rate_hz or {key}.horizon_steps, or "
                         "shorten simulation.duration_s")
    if est.physics_steps > MAX_PHYSICS_STEPS:
        raise ValueError(f"plant.timestep_s: {sim.duration_s:g} s in MuJoCo steps of {scenario.plant.timestep_s:g} s "
                         f"is {est.physics_steps:,} physics steps, about "
                         f"{_hours(est.physics_steps * PHYSICS_STEP_COST_S)} of work (about "
                         f"{1e6 * PHYSICS_STEP_COST_S:g} us a step), more than the limit of {MAX_PHYSICS_STEPS:,} "
                         "(about an hour); raise plant.timestep_s or shorten simulation.duration_s")
    return est


def check_run_fits(scenario: Scenario, out_dir: Path | str) -> RunEstimate:
    """Raise :class:`ValueError` (one line with the estimate) if ``scenario`` would need more
    memory than :func:`max_run_memory_bytes`, more disk than is free where ``out_dir`` goes,
    or more work than :func:`check_run_work` allows."""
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
    return check_run_work(scenario, est)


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


def summary_table(metrics: dict, meta: dict) -> str:
    windows = meta.get("metric_settings") or dataclasses.asdict(MetricSettings())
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
