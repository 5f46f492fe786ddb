"""Running a plan: every combination's single run (and its sweep, through the batch engine),
ranked and written to the results directory."""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path

import numpy as np

from ...sim.batch import METRIC_KEYS
from .figures import write_figures
from .html import build_html
from .outcome import Outcome, ranking_document, write_csv
from .planning import CHUNK_SIZE, Combination, Plan, SweepPlan, combination_problems
from .ranking import rank


#: Samples of a single run kept for the report and figures (a longer run keeps every k-th).
KEEP_SAMPLES = 100_000
#: The signals the report and figures draw.
DRAWN_SIGNALS = ("t", "x_r", "y_r", "theta_r", "v_r", "omega_r", "x", "y", "theta", "v", "omega",
                 "position_error", "e_x", "e_y", "e_theta", "u_R", "u_L", "mass")


def _drawn(result, label: str, scenario, meta: dict, metrics: dict):
    """The run as :class:`ddmr.analysis.results.RunData` (what the report draws): the
    samples before a divergence, at most :data:`KEEP_SAMPLES` of them."""
    from ..results import RunData
    n = len(result.t_s) - (0 if result.ok else 1)
    step = max(1, math.ceil(n / KEEP_SAMPLES))
    idx = np.unique(np.r_[np.arange(0, n, step), n - 1]) if n > 0 else np.zeros(0, dtype=np.int64)
    signals = {}
    for k in DRAWN_SIGNALS:
        if k in result.signals:
            v = np.asarray(result.signals[k], dtype=float)[idx].copy()
            v[~np.isfinite(v)] = np.nan
            signals[k] = v
    return RunData(label=label, path=Path(label), scenario=scenario.model_dump(mode="json", exclude_none=True),
                   metrics=metrics, meta=meta, signals=signals,
                   diverged_at_s=None if result.ok else float(result.diverged_at_s))


def _single(c: Combination):
    """The combination's single run: its record (metrics, status, warnings, wall time) and drawing."""
    from ...scenario.checks import run_warnings
    from ..metrics import MetricSettings, run_metrics
    from ..run import divergence_reason, planner_warnings
    spec = c.spec
    period = spec.sim_kwargs["control_period_s"]
    # compile (or load from the cache) the kernels first, so that the wall time is the run's own
    dataclasses.replace(spec, sim_kwargs={**spec.sim_kwargs, "duration_s": 5 * period}).simulate()
    wall = time.perf_counter()
    result = spec.simulate()
    wall = time.perf_counter() - wall
    # as `ddmr run` (ddmr.analysis.run.write_run): the same functions on the same run
    metrics = run_metrics(result, MetricSettings(**c.scenario.metrics.model_dump())) if len(result.t_s) > 1 else {}
    warnings = run_warnings(c.scenario, metrics, diverged=not result.ok) + planner_warnings(result)
    reason = None if result.ok else divergence_reason(result)
    record = dict(controller=c.id, tracking=c.track, velocity_loop=c.loop, overrides=c.overrides,
                  status="ok" if result.ok else "diverged", ok=bool(result.ok), reason=reason,
                  diverged_at_s=None if result.ok else float(result.diverged_at_s), wall_time_s=wall,
                  samples=int(len(result.t_s)),
                  substeps_used=int(result.meta["substeps"]), warnings=warnings,
                  metrics={k: metrics.get(k) for k in METRIC_KEYS}, planner=result.meta.get("planner"))
    meta = dict(status=record["status"], reason=reason, warnings=warnings, substeps_used=record["substeps_used"])
    return record, _drawn(result, c.id, c.scenario, meta, metrics)


def _sweep(c: Combination, sp: SweepPlan, loop: str, tick) -> dict:
    """The sweep's draws with the combination, through the batch engine: its summary."""
    from ...sweep.run import build_runs, simulate_runs
    from ..sweep_report import controller_summary, path_end_times
    n = sp.draws
    parts, wall = [], 0.0
    for start in range(0, n, CHUNK_SIZE):
        stop = min(n, start + CHUNK_SIZE)
        values = {k: col.take(start, stop) for k, col in sp.columns.items()}
        t0 = time.perf_counter()
        runs = build_runs(c.resolved, loop, values, first=start, count=stop - start)
        built = time.perf_counter() - t0
        if start == 0:          # compile (or load) the batch kernels before the clock runs
            simulate_runs([(s, dataclasses.replace(r, sim_kwargs={**r.sim_kwargs, "duration_s":
                                                                  5 * r.sim_kwargs["control_period_s"]}))
                           for s, r in runs])
        t0 = time.perf_counter()
        parts.append(simulate_runs(runs))
        wall += built + time.perf_counter() - t0
        tick(stop - start)
    per_run = {k: np.concatenate([p[k] for p in parts]) for k in (*METRIC_KEYS, "ok")}
    # as `ddmr sweep` summarises (summary.json): a capture only after the path ended is not counted
    summary = controller_summary(per_run, path_end_times(c.resolved, sp.columns, n))
    return dict(runs=summary["runs"], captured_fraction=summary["captured_fraction"],
                diverged_fraction=summary["diverged_fraction"], wall_time_s=wall,
                wall_time_per_run_s=wall / max(n, 1), metrics={k: summary[k] for k in METRIC_KEYS})


def run_compare(p: Plan, out, *, force: bool = False, progress=None) -> Outcome:
    """Claim ``out`` (:func:`ddmr.analysis.outputs.output_directory`), check the sweep's
    draws, run every combination (and its sweep), rank them and write the directory.
    ``progress(stage, done, total)`` is told how far it is."""
    from ..outputs import output_directory
    from ..run import resolved_toml
    tick = progress or (lambda stage, done, total: None)
    with output_directory(out, kind="compare", force=force) as target:
        if p.sweep is not None:
            _check_draws(p)
        records, runs = [], []
        for i, c in enumerate(p.combos):
            tick("single runs", i, len(p.combos))
            record, drawn = _single(c)
            records.append(record)
            runs.append(drawn)
        tick("single runs", len(p.combos), len(p.combos))
        if p.sweep is not None:
            total, done = p.sweep.draws * len(p.combos), [0]

            def runs_done(k):
                done[0] += k
                tick("sweep runs", done[0], total)
            for record, c, loop in zip(records, p.combos, p.sweep.sweep.controllers):
                record["sweep"] = _sweep(c, p.sweep, loop, runs_done) if c.sweeps else None
        ranked = rank(records, p.rank_by)
        outcome = Outcome(ranked, runs, target, p.rank_by, p)
        tmp = target.tmp
        (tmp / "scenario.toml").write_text(resolved_toml(p.base))
        (tmp / "ranking.json").write_text(json.dumps(ranking_document(outcome), indent=2) + "\n")
        write_csv(tmp / "ranking.csv", ranked, sweep=p.sweep is not None)
        tick("drawing", 0, 2)
        pngs = write_figures(outcome, tmp / "figures")
        tick("drawing", 1, 2)
        (tmp / "report.html").write_text(build_html(outcome, figures=pngs), encoding="utf-8")
        tick("drawing", 2, 2)
    return outcome


def _check_draws(p: Plan) -> None:
    """Every draw of the sweep with every combination, before anything runs."""
    from ...scenario.load import ScenarioError
    from ...sweep.run import check_draws
    problems = {}
    for c, loop in zip(p.combos, p.sweep.sweep.controllers):
        if not c.sweeps:
            continue
        try:
            check_draws(p.sweep.sweep.model_copy(update={"controllers": [loop]}), c.resolved, p.sweep.columns,
                        source=p.sweep.path, parallel=True)
        except ScenarioError as exc:
            problems[c.id] = exc.problems
    if problems:
        raise ScenarioError(combination_problems(problems))
