"""Many runs at once, in parallel over the cores, keeping only metrics.

Each run has its own plant (with payload phases), nominal model, controller constants,
initial state and noise seed; they share the reference, the timing and the integrator.

* Sampled mode with RK4 (the usual sweep) runs :data:`LANES` runs together: the
  controller of each, then one RK4 substep of all their plants at once, which compiles to
  SIMD code (:func:`ddmr.model.plant.plant_rk4_step` on scalars). The metrics are summed
  as the runs go, so memory does not grow with the duration.
* Any other mode or integrator runs each run through :func:`ddmr.sim.engine._run_kernel`,
  the single-run loop, logging into a per-run buffer reduced to :data:`METRIC_KEYS`.

Either way every equation is the single-run engine's own function, so a run of the batch
equals the same run of :func:`ddmr.simulate` bit for bit (``tests/sim/test_batch.py``).
A run that diverged has ``ok`` False and NaN metrics.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np

from .._jit import jit_inline
from ..control.tracking import N_CTRL_STATE, ControllerConsts, controller_eval
from ..model.motor import saturate
from ..model.plant import (ACTUATOR_DC, I_L, I_R, N_STATE, X, Y, PlantConsts, plant_rk4_step,
                           wheel_drive_torques)
from .engine import (_LOG_LABELS, _diverged, _measure, _phase_consts, _run_kernel, draw_noise,
                     reference_grid, run_inputs)
from .integrators import get_integrator

METRIC_KEYS = ("e_x_iae", "e_x_ise", "e_x_itae", "e_x_rms", "e_x_max",
               "e_y_iae", "e_y_ise", "e_y_itae", "e_y_rms", "e_y_max",
               "e_theta_iae", "e_theta_ise", "e_theta_itae", "e_theta_rms", "e_theta_max",
               "max_position_error_after_10s_m", "capture_time_s",
               "tau_R_peak_nm", "tau_R_rms_nm", "tau_L_peak_nm", "tau_L_rms_nm",
               "electrical_energy_j", "supply_saturated_fraction")
CAPTURE_M = 0.05
AFTER_S = 10.0
_N_LOG = len(_LOG_LABELS)


@numba.njit(cache=True, error_model="numpy")
def _cc_from_row(r):
    return ControllerConsts(int(r[0]), r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8], r[9], r[10],
                            r[11], r[12], r[13], r[14], r[15], r[16], r[17], r[18], r[19], r[20],
                            r[21], r[22], r[23], r[24], r[25], r[26], r[27], r[28], r[29], r[30])


N_ACC = 28      # running sums of one run's metrics, see _metrics_add


@jit_inline
def _metrics_reset(acc):
    for j in range(N_ACC):
        acc[j] = 0.0
    acc[18] = -1.0      # largest position error after AFTER_S [m]
    acc[19] = -1.0      # last sample outside the capture radius


@jit_inline
def _metrics_add(acc, k, t, e_x, e_y, e_th, pos_err, u_r, u_l, i_r, i_l, tau_r, tau_l, u_max):
    """Add logged sample ``k`` (time ``t`` [s]) to the running sums ``acc`` (N_ACC,):
    per error, IAE, ISE, ITAE (trapezoid rule), Σe², max|e|; then the capture and late
    errors, the torques, the supply saturation and the electrical power."""
    t_prev = acc[27]
    errors = (e_x, e_y, e_th)
    for m in range(3):
        e = errors[m]
        acc[5 * m + 3] += e * e
        acc[5 * m + 4] = max(acc[5 * m + 4], abs(e))
        if k > 0:
            dt = t - t_prev
            ep = acc[15 + m]
            acc[5 * m] += 0.5 * dt * (abs(e) + abs(ep))
            acc[5 * m + 1] += 0.5 * dt * (e * e + ep * ep)
            acc[5 * m + 2] += 0.5 * dt * (t * abs(e) + t_prev * abs(ep))
        acc[15 + m] = e
    if t >= AFTER_S - 1e-9 and pos_err > acc[18]:
        acc[18] = pos_err
    if pos_err >= CAPTURE_M:
        acc[19] = k
    acc[20] = max(acc[20], abs(tau_r))
    acc[21] = max(acc[21], abs(tau_l))
    acc[22] += tau_r * tau_r
    acc[23] += tau_l * tau_l
    if max(abs(u_r), abs(u_l)) >= u_max * (1.0 - 1e-9):
        acc[26] += 1.0
    power = u_r * i_r + u_l * i_l
    if k > 0:
        acc[24] += 0.5 * (t - t_prev) * (power + acc[25])
    acc[25] = power
    acc[27] = t


@jit_inline
def _metrics_finish(acc, n, period, dc, out):
    """:data:`METRIC_KEYS` of a completed run of ``n`` samples into ``out``; NaN for none."""
    for m in range(3):
        for j in range(3):
            out[5 * m + j] = acc[5 * m + j]
        out[5 * m + 3] = math.sqrt(acc[5 * m + 3] / n)
        out[5 * m + 4] = acc[5 * m + 4]
    out[15] = acc[18] if acc[18] >= 0.0 else math.nan
    last_out = int(acc[19])
    out[16] = math.nan if last_out == n - 1 else (last_out + 1) * period
    out[17] = acc[20]
    out[18] = math.sqrt(acc[22] / n)
    out[19] = acc[21]
    out[20] = math.sqrt(acc[23] / n)
    out[21] = acc[24] if dc else math.nan
    out[22] = acc[26] / n
    for j in range(out.shape[0]):
        if not math.isfinite(out[j]):
            out[j] = math.nan


@numba.njit(cache=True, error_model="numpy")
def log_metrics(log, n, period, dc, u_max, out):
    """:data:`METRIC_KEYS` of a completed log's ``n`` rows, as
    :func:`ddmr.analysis.metrics.run_metrics` computes them (trapezoid rule)."""
    acc = np.empty(N_ACC)
    _metrics_reset(acc)
    for k in range(n):
        r = log[k]
        _metrics_add(acc, k, r[0], r[13], r[14], r[15], math.hypot(r[1] - r[6], r[2] - r[7]),
                     r[21], r[22], r[11], r[12], r[23], r[24], u_max)
    _metrics_finish(acc, n, period, dc, out)


@numba.njit(cache=True, error_model="numpy", parallel=True)
def _batch_kernel(z0, ref, ref_step, n_steps, substeps, period, continuous, a, b, c, classic_rk4,
                  phases, phase_steps,
                  pn_rows, cc_rows, noise_std, noise_seed, cpr, delay, dc, u_max, out, ok,
                  trace_every, traces):
    """Any mode and integrator: each run through :func:`ddmr.sim.engine._run_kernel`."""
    for i in numba.prange(z0.shape[0]):
        log = np.empty((n_steps + 1, _N_LOG))
        noise = np.zeros((n_steps + 1, 5))
        if noise_std[i].sum() > 0.0:
            draw_noise(noise_std[i], noise_seed[i], noise)
        z = z0[i].copy()
        rows = _run_kernel(z, ref, ref_step, n_steps, substeps, period, continuous, a, b, c, classic_rk4,
                           phases[i], phase_steps[i], _phase_consts(pn_rows[i]),
                           _cc_from_row(cc_rows[i]), noise, cpr, delay, log)
        ok[i] = rows > 0
        if rows > 0:
            log_metrics(log, rows, period, dc, u_max[i], out[i])
        for j in range(traces.shape[1]):
            k = j * trace_every
            if k < abs(rows) - (0 if rows > 0 else 1):
                traces[i, j] = math.hypot(log[k, 1] - log[k, 6], log[k, 2] - log[k, 7])


# The SIMD path: LANES runs advance together; their plant states, held commands and plant
# constants live in one flat array ``w`` as ``w[row * LANES + lane]`` (one buffer with
# constant offsets, so that LLVM proves the rows apart and vectorises the loop over lanes).
LANES = 16
_W_U = N_STATE            # rows of the held command (u_R, u_L)
_W_C = N_STATE + 2        # rows of the 12 PlantConsts fields
_W_ROWS = N_STATE + 2 + 12


@jit_inline
def _lanes_rk4(w, actuator, h):
    """One :func:`ddmr.model.plant.plant_rk4_step` of every lane of ``w``."""
    for l in range(LANES):
        c = PlantConsts(actuator, w[(_W_C + 1) * LANES + l], w[(_W_C + 2) * LANES + l],
                        w[(_W_C + 3) * LANES + l], w[(_W_C + 4) * LANES + l], w[(_W_C + 5) * LANES + l],
                        w[(_W_C + 6) * LANES + l], w[(_W_C + 7) * LANES + l], w[(_W_C + 8) * LANES + l],
                        w[(_W_C + 9) * LANES + l], w[(_W_C + 10) * LANES + l], w[(_W_C + 11) * LANES + l])
        s = (w[l], w[LANES + l], w[2 * LANES + l], w[3 * LANES + l],
             w[4 * LANES + l], w[5 * LANES + l], w[6 * LANES + l], w[7 * LANES + l])
        r = plant_rk4_step(s, w[_W_U * LANES + l], w[(_W_U + 1) * LANES + l], c, h)
        for j in range(N_STATE):
            w[j * LANES + l] = r[j]


@jit_inline
def _set_lane_consts(w, l, row):
    for j in range(12):
        w[(_W_C + j) * LANES + l] = row[j]


@numba.njit(cache=True, error_model="numpy", parallel=True)
def _lanes_kernel(z0, ref, n_steps, substeps, period, actuator, phases, phase_steps, pn_rows, cc_rows,
                  noise_std, noise_seed, cpr, delay, u_max, out, ok, trace_every, traces):
    """Sampled mode, RK4: groups of LANES runs, the controller run by run (the very code of
    :func:`ddmr.sim.engine._run_kernel`), the plant substeps in SIMD over the group, the
    metrics summed as the run goes (no log)."""
    n = z0.shape[0]
    h = period / substeps
    n_phase = phase_steps.shape[1]
    dc = actuator == ACTUATOR_DC
    for g in numba.prange((n + LANES - 1) // LANES):
        lo = g * LANES
        nl = min(LANES, n - lo)
        w = np.zeros(_W_ROWS * LANES)
        xc = np.empty((LANES, N_CTRL_STATE))
        phase = np.zeros(LANES, dtype=np.int64)
        live = np.zeros(LANES, dtype=np.bool_)
        acc = np.empty((LANES, N_ACC))
        counts = np.zeros((LANES, 2))
        queue = np.zeros((LANES, delay + 1, 2))
        noisy = False
        for l in range(nl):
            noisy = noisy or noise_std[lo + l].sum() > 0.0
        noise = np.zeros((LANES, n_steps + 1 if noisy else 1, 5))
        for l in range(LANES):
            i = lo + min(l, nl - 1)          # spare lanes copy a real run's constants, at rest
            _set_lane_consts(w, l, phases[i, 0])
            if l < nl:
                live[l] = True
                for j in range(N_STATE):
                    w[j * LANES + l] = z0[i, j]
                xc[l] = z0[i, N_STATE:]
                _metrics_reset(acc[l])
                if noise_std[i].sum() > 0.0:
                    draw_noise(noise_std[i], noise_seed[i], noise[l])
        s = np.empty(N_STATE)
        meas = np.empty(N_STATE)
        dxc = np.empty(N_CTRL_STATE)
        info = np.empty(8)
        for k in range(n_steps + 1):
            r = ref[k]
            for l in range(nl):
                if not live[l]:
                    continue
                i = lo + l
                while phase[l] + 1 < n_phase and k >= phase_steps[i, phase[l] + 1]:
                    phase[l] += 1
                    _set_lane_consts(w, l, phases[i, phase[l]])
                pc = _phase_consts(phases[i, phase[l]])
                pn = _phase_consts(pn_rows[i])
                for j in range(N_STATE):
                    s[j] = w[j * LANES + l]
                _measure(s, k, noise[l, k if noisy else 0], cpr, counts[l], period, pn, meas)
                u_r, u_l = controller_eval(meas, xc[l], r, _cc_from_row(cc_rows[i]), pn, dxc, info)
                queue[l, k % (delay + 1), 0] = u_r
                queue[l, k % (delay + 1), 1] = u_l
                if k >= delay:
                    u_r = queue[l, (k - delay) % (delay + 1), 0]
                    u_l = queue[l, (k - delay) % (delay + 1), 1]
                else:
                    u_r = 0.0
                    u_l = 0.0
                tau_r, tau_l = wheel_drive_torques(s[I_R], s[I_L], u_r, u_l, pc)
                pos_err = math.hypot(r[0] - s[X], r[1] - s[Y])
                _metrics_add(acc[l], k, k * period, info[0], info[1], info[2], pos_err,
                             saturate(u_r, pc.u_max), saturate(u_l, pc.u_max), s[I_R], s[I_L],
                             tau_r, tau_l, u_max[i])
                if k % trace_every == 0 and k // trace_every < traces.shape[1]:
                    traces[i, k // trace_every] = pos_err
                for m in range(N_CTRL_STATE):
                    xc[l, m] += period * dxc[m]
                w[_W_U * LANES + l] = u_r
                w[(_W_U + 1) * LANES + l] = u_l
            if k == n_steps:
                break
            for _ in range(substeps):
                _lanes_rk4(w, actuator, h)
            for l in range(nl):
                if not live[l]:
                    continue
                for j in range(N_STATE):
                    s[j] = w[j * LANES + l]
                if _diverged(s) or not math.isfinite(xc[l, 0]):
                    live[l] = False             # no metrics; the lane idles at rest
                    for j in range(N_STATE + 2):
                        w[j * LANES + l] = 0.0
        for l in range(nl):
            ok[lo + l] = live[l]
            if live[l]:
                _metrics_finish(acc[l], n_steps + 1, period, dc, out[lo + l])


_SHARED_TIMING = ("duration_s", "control_period_s", "substeps", "mode", "integrator")


def simulate_batch(specs: Sequence, *, trace_every: int = 0) -> dict[str, np.ndarray]:
    """Metrics of many runs, computed in parallel on all cores.

    Parameters
    ----------
    specs : sequence of :class:`ddmr.scenario.RunSpec`
        Runs (e.g. from :func:`ddmr.scenario.build`) that share the trajectory, the timing
        (duration, control period, substeps, mode, integrator), the actuator kind, the
        encoder and the delay. Plant, payloads, model, gains, limits, initial state and
        noise may differ per run.

    trace_every : int
        With ``k > 0``, also return ``"position_error_trace"`` (N, T): the position error
        [m] every ``k`` control samples (NaN after a divergence), and ``"trace_t_s"`` (T,).

    Returns
    -------
    dict
        ``{metric: ndarray (N,)}`` for :data:`METRIC_KEYS` (NaN where a metric does not
        exist, e.g. no capture) and ``"ok"``: bool (N,), False where a run diverged.
    """
    if isinstance(trace_every, bool) or not isinstance(trace_every, int) or trace_every < 0:
        raise ValueError(f"`trace_every` must be an integer >= 0, got {trace_every!r}.")
    if not specs:
        raise ValueError("`specs` is empty.")
    first = specs[0]
    for k, s in enumerate(specs):
        if any(s.sim_kwargs[key] != first.sim_kwargs[key] for key in _SHARED_TIMING):
            raise ValueError(f"run {k}: the runs of a batch need the same {', '.join(_SHARED_TIMING)}.")
        if s.trajectory != first.trajectory or s.plant.is_dc != first.plant.is_dc:
            raise ValueError(f"run {k}: the runs of a batch need the same trajectory and actuator kind.")
        d, d0 = s.disturbances, first.disturbances
        if (d.encoder_counts_per_rev, d.delay_samples) != (d0.encoder_counts_per_rev, d0.delay_samples):
            raise ValueError(f"run {k}: the runs of a batch need the same encoder and delay.")
    kw = first.sim_kwargs
    period, substeps = float(kw["control_period_s"]), int(kw["substeps"])
    n_steps = int(round(kw["duration_s"] / period))
    tab = get_integrator(kw["integrator"])
    ref, ref_step = reference_grid(first.trajectory, n_steps, substeps, period / substeps,
                                   kw["mode"] == "continuous")
    n = len(specs)
    runs = [run_inputs(s.plant, s.nominal_plant, s.controller, s.disturbances, s.disturbances.payloads,
                       s.sim_kwargs["initial_state"], ref[0], period) for s in specs]
    n_phase = max(r.phases.shape[0] for r in runs)
    phases = np.zeros((n, n_phase, 12))
    phase_steps = np.full((n, n_phase), n_steps + 2, dtype=np.int64)     # padding: never reached
    for i, r in enumerate(runs):
        phase_steps[i, :r.phases.shape[0]] = r.phase_steps
        phases[i] = r.phases[-1]
        phases[i, :r.phases.shape[0]] = r.phases
    pn_rows = np.array([r.pn for r in runs], dtype=float)
    cc_rows = np.array([r.cc for r in runs], dtype=float)
    z0 = np.array([r.z0 for r in runs])
    noise_std = np.array([r.noise_std for r in runs])
    noise_seed = np.array([r.noise_seed for r in runs], dtype=np.int64)
    u_max = np.array([s.plant.input_limit for s in specs], dtype=float)
    out = np.full((n, len(METRIC_KEYS)), np.nan)
    ok = np.zeros(n, dtype=np.bool_)
    traces = np.full((n, n_steps // trace_every + 1 if trace_every else 0), np.nan)
    d0 = first.disturbances
    cpr, delay = int(d0.encoder_counts_per_rev or 0), min(int(d0.delay_samples), n_steps + 1)
    if kw["mode"] == "sampled" and kw["integrator"] == "rk4":
        _lanes_kernel(z0, ref, n_steps, substeps, period, int(phases[0, 0, 0]), phases, phase_steps,
                      pn_rows, cc_rows, noise_std, noise_seed, cpr, delay, u_max, out, ok,
                      max(trace_every, 1), traces)
    else:
        _batch_kernel(z0, ref, ref_step, n_steps, substeps, period, kw["mode"] == "continuous",
                      tab.a, tab.b, tab.c, kw["integrator"] == "rk4", phases, phase_steps, pn_rows,
                      cc_rows, noise_std, noise_seed, cpr, delay, first.plant.is_dc, u_max, out, ok,
                      max(trace_every, 1), traces)
    result = {key: out[:, j] for j, key in enumerate(METRIC_KEYS)}
    result["ok"] = ok
    if trace_every:
        result["position_error_trace"] = traces
        result["trace_t_s"] = np.arange(traces.shape[1]) * trace_every * period
    return result
