"""Many runs at once, in parallel over the cores, keeping only metrics.

Each run has its own plant (with payload phases), nominal model, controller constants,
initial state and noise seed; they share the reference, the timing and the integrator.

* Sampled mode with RK4 (the usual sweep) runs :data:`LANES` runs together, each step of
  the loop (measurement, controller, metrics; each RK4 substep) once for all of them, in
  code that compiles to SIMD instructions: the equations are written on scalars
  (:func:`ddmr.model.plant.plant_rk4_step`, :func:`ddmr.control.tracking.controller_law`)
  with vectorisable sin/cos (:mod:`ddmr._vecmath`). The metrics are summed as the runs
  go, so memory does not grow with the duration.
* Any other mode or integrator, a fractional or a measurement delay, and batches of fewer
  than :data:`MIN_LANE_RUNS` runs of a velocity loop, go run by run through :func:`ddmr.sim.loop.run_kernel`, the
  single-run loop, logging into a per-run buffer reduced to :data:`METRIC_KEYS`.

Either way every equation is the single-run engine's own function, so a run of the batch
equals the same run of :func:`ddmr.simulate` bit for bit (``tests/sim/test_batch.py``).
A run that diverged has ``ok`` False and, as in :func:`ddmr.analysis.metrics.run_metrics`,
the metrics of its samples before the divergence (none of the late window, the capture or
the payloads).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .._layout import flatten
from .bundles import BatchOut, BatchRuns, Clock
from .inputs import check_run, reference_grid, run_inputs
from .integrators import get_integrator
from .kernels import kernel_key, kernels
from .lanes import LANES, MIN_LANE_RUNS, N_PC, log_metrics  # noqa: F401
from .streaming import METRIC_KEYS
from .windows import MetricSettings

#: the metrics a run that diverged does not have (as run_metrics)
_NOT_DIVERGED = [j for j, k in enumerate(METRIC_KEYS)
                 if k in ("max_position_error_late_m", "capture_time_s") or k.startswith("payload")]
_SHARED_TIMING = ("duration_s", "control_period_s", "substeps", "mode", "integrator")


def simulate_batch(specs: Sequence, *, trace_every: int = 0) -> dict[str, np.ndarray]:
    """Metrics of many runs, computed in parallel on all cores.

    Parameters
    ----------
    specs : sequence of :class:`ddmr.scenario.RunSpec`
        Runs (e.g. from :func:`ddmr.scenario.build`) that share the trajectory, the timing
        (duration, control period, substeps, mode, integrator), the actuator kind, the
        encoder and the delay. Plant, payloads, model, gains, limits, initial state,
        noise and the metric settings (``spec.metrics``, a
        :class:`ddmr.sim.windows.MetricSettings`) may differ per run.

    trace_every : int
        With ``k > 0``, also return ``"position_error_trace"`` (N, T): the position error
        [m] every ``k`` control samples (NaN after a divergence), and ``"trace_t_s"`` (T,).

    Returns
    -------
    dict
        ``{metric: ndarray (N,)}`` for :data:`METRIC_KEYS` (NaN where a metric does not
        exist, e.g. no capture; a run that diverged has those of its samples before the
        divergence, as :func:`ddmr.analysis.metrics.run_metrics` gives) and ``"ok"``: bool
        (N,), False where a run diverged.
    """
    if isinstance(trace_every, bool) or not isinstance(trace_every, int) or trace_every < 0:
        raise ValueError(f"`trace_every` must be an integer >= 0, got {trace_every!r}.")
    if not specs:
        raise ValueError("`specs` is empty.")
    first = specs[0]
    for k, s in enumerate(specs):
        try:                                # the single run's own check of its settings
            check_run(s.plant, s.controller, s.trajectory, disturbances=s.disturbances,
                      nominal_plant=s.nominal_plant, **s.sim_kwargs)
        except (TypeError, ValueError) as exc:
            raise type(exc)(f"run {k}: {exc}") from None
        if getattr(s, "backend", None) is not None:
            raise ValueError(f"run {k}: a MuJoCo plant (plant.model = 'mujoco') runs only in the single-run "
                             "engine (ddmr run), not in a batch or a sweep")
        if s.controller.kinematic.single_run_only:
            raise ValueError(f"run {k}: tracking {s.controller.kinematic.name!r} runs only in the single-run "
                             "engine (ddmr run, ddmr compare without --sweep), not in a batch or a sweep")
        if any(s.sim_kwargs[key] != first.sim_kwargs[key] for key in _SHARED_TIMING):
            raise ValueError(f"run {k}: the runs of a batch need the same {', '.join(_SHARED_TIMING)}.")
        if s.trajectory != first.trajectory or s.plant.actuator.kind != first.plant.actuator.kind:
            raise ValueError(f"run {k}: the runs of a batch need the same trajectory and actuator kind.")
        d, d0 = s.disturbances, first.disturbances
        if ((d.encoder_counts_per_rev, d.delay_samples, d.delay_s, d.measurement_delay_s,
             s.plant.actuator.transport_delay_s)
                != (d0.encoder_counts_per_rev, d0.delay_samples, d0.delay_s, d0.measurement_delay_s,
                    first.plant.actuator.transport_delay_s)):
            raise ValueError(f"run {k}: the runs of a batch need the same encoder and delays.")
    kw = first.sim_kwargs
    period, substeps = float(kw["control_period_s"]), int(kw["substeps"])
    n_steps = int(round(kw["duration_s"] / period))
    tab = get_integrator(kw["integrator"])
    ref, ref_step = reference_grid(first.trajectory, n_steps, substeps, period / substeps,
                                   kw["mode"] == "continuous")
    n = len(specs)
    runs = [run_inputs(s.plant, s.nominal_plant, s.controller, s.disturbances, s.disturbances.payloads,
                       s.sim_kwargs["initial_state"], ref[0], period, n_steps) for s in specs]
    n_phase = max(r.phases.shape[0] for r in runs)
    phases = np.zeros((n, n_phase, N_PC))
    phase_steps = np.full((n, n_phase), n_steps + 2, dtype=np.int64)     # padding: never reached
    jumps = np.zeros((n, n_phase, 4))
    jumps[:, :, 0] = jumps[:, :, 3] = 1.0
    for i, r in enumerate(runs):
        phase_steps[i, :r.phases.shape[0]] = r.phase_steps
        phases[i] = r.phases[-1]
        phases[i, :r.phases.shape[0]] = r.phases
        jumps[i, :r.phases.shape[0]] = r.jumps
    windows = np.array([[m.late_after_s, m.capture_radius_m]
                        for m in (getattr(s, "metrics", None) or MetricSettings() for s in specs)], dtype=float)
    pn_rows = np.array([r.pn for r in runs], dtype=float)
    width = max(len(flatten(r.cc)) for r in runs)
    cc_rows = np.zeros((n, width))                  # each row: its controller's constants, flattened
    for i, r in enumerate(runs):
        row = flatten(r.cc)
        cc_rows[i, :len(row)] = row
    z0 = np.array([r.z0 for r in runs])
    noise_std = np.array([r.noise_std for r in runs])
    noise_seed = np.array([r.noise_seed for r in runs], dtype=np.int64)
    u_max = np.array([s.plant.input_limit for s in specs], dtype=float)
    out = np.full((n, len(METRIC_KEYS)), np.nan)
    ok = np.zeros(n, dtype=np.bool_)
    traces = np.full((n, n_steps // trace_every + 1 if trace_every else 0), np.nan)
    delay, timing = runs[0].delay, runs[0].timing     # (the same in every run, checked above)
    cpr = int(first.disturbances.encoder_counts_per_rev or 0)
    whole = not timing.any()        # only whole samples of actuation delay: the SIMD lanes run it
    every = max(trace_every, 1)
    clock = Clock(n_steps, substeps, period, kw["mode"] == "continuous", ref_step)
    # one kernel call per type of controller constants and kinds (the loop of ddmr's that runs)
    parts = [(kernel_key(r.cc), r.cc.loop[0], r.cc.track[0]) for r in runs]
    for key in dict.fromkeys(parts):
        run_idx = np.array([i for i, c in enumerate(parts) if c == key])
        k = kernels(runs[run_idx[0]].cc)
        kind, tkind = int(key[1]), int(key[2])
        per_run = np.ones(run_idx.size, dtype=np.bool_)
        if kw["mode"] == "sampled" and kw["integrator"] == "rk4" and whole and run_idx.size >= MIN_LANE_RUNS:
            per_run[:] = False                      # (fewer runs than pay for a group's lanes: run by run)
        for lanes, idx in ((True, run_idx[~per_run]), (False, run_idx[per_run])):
            if idx.size == 0:
                continue
            these = BatchRuns(z0[idx], phases[idx], phase_steps[idx], jumps[idx], pn_rows[idx], cc_rows[idx],
                              noise_std[idx], noise_seed[idx], u_max[idx], windows[idx])
            res = BatchOut(out[idx], ok[idx], every, traces[idx])
            # (the kernels take the bundles' fields by name: see batch_kernel on numba's parallel loops)
            if lanes:
                k["lanes_kernel"](ref=ref, n_steps=n_steps, substeps=substeps, period=period,
                                  actuator=int(runs[idx[0]].pn.actuator), kind=kind, tkind=tkind, cpr=cpr,
                                  delay=delay, **these._asdict(), **res._asdict())
            else:
                k["batch_kernel"](ref=ref, clock=clock, tab=tab, cpr=cpr, delay=delay, timing=timing,
                                  dc=first.plant.is_dc, **these._asdict(), **res._asdict())
            out[idx], ok[idx], traces[idx] = res.metrics, res.ok, res.traces
    out[np.ix_(~ok, _NOT_DIVERGED)] = np.nan     # (it captured nothing)
    result = {key: out[:, j] for j, key in enumerate(METRIC_KEYS)}
    result["ok"] = ok
    if trace_every:
        result["position_error_trace"] = traces
        result["trace_t_s"] = np.arange(traces.shape[1]) * trace_every * period
    return result
