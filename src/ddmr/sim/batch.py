"""Many runs at once: the single-run kernel, in parallel over runs, keeping only metrics.

Each run has its own plant (with payload phases), nominal model, controller constants,
initial state and noise seed; they share the reference, the timing and the integrator.
Every run goes through exactly :func:`ddmr.sim.engine._run_kernel`, the single-run loop,
so a run of the batch equals the same run of :func:`ddmr.simulate` bit for bit; its log
lives in a per-run buffer and is reduced to :data:`METRIC_KEYS` before the next run.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np

from ..control.tracking import ControllerConsts
from .engine import _LOG_LABELS, _phase_consts, _run_kernel, draw_noise, reference_grid, run_inputs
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


@numba.njit(cache=True, error_model="numpy")
def log_metrics(log, n, ok, dc, u_max, out):
    """:data:`METRIC_KEYS` of a log's first ``n`` rows into ``out``, as
    :func:`ddmr.analysis.metrics.run_metrics` computes them (trapezoid rule); NaN for none."""
    for m in range(3):
        c = 13 + m                       # e_x, e_y, e_theta
        iae = 0.0
        ise = 0.0
        itae = 0.0
        sq = 0.0
        mx = 0.0
        for k in range(n):
            e = log[k, c]
            sq += e * e
            mx = max(mx, abs(e))
            if k > 0:
                dt = log[k, 0] - log[k - 1, 0]
                ep = log[k - 1, c]
                iae += 0.5 * dt * (abs(e) + abs(ep))
                ise += 0.5 * dt * (e * e + ep * ep)
                itae += 0.5 * dt * (log[k, 0] * abs(e) + log[k - 1, 0] * abs(ep))
        out[5 * m] = iae
        out[5 * m + 1] = ise
        out[5 * m + 2] = itae
        out[5 * m + 3] = math.sqrt(sq / n)
        out[5 * m + 4] = mx
    late_max = -1.0
    last_out = -1
    for k in range(n):
        pe = math.hypot(log[k, 1] - log[k, 6], log[k, 2] - log[k, 7])
        if log[k, 0] >= AFTER_S - 1e-9 and pe > late_max:
            late_max = pe
        if pe >= CAPTURE_M:
            last_out = k
    out[15] = late_max if (late_max >= 0.0 and ok) else math.nan
    if not ok or last_out == n - 1:
        out[16] = math.nan
    else:
        out[16] = log[last_out + 1, 0] if last_out >= 0 else log[0, 0]
    for w in range(2):
        c = 23 + w                       # tau_R, tau_L
        pk = 0.0
        sq = 0.0
        for k in range(n):
            pk = max(pk, abs(log[k, c]))
            sq += log[k, c] * log[k, c]
        out[17 + 2 * w] = pk
        out[18 + 2 * w] = math.sqrt(sq / n)
    energy = 0.0
    sat = 0
    for k in range(n):
        if max(abs(log[k, 21]), abs(log[k, 22])) >= u_max * (1.0 - 1e-9):
            sat += 1
        if k > 0:
            p1 = log[k, 21] * log[k, 11] + log[k, 22] * log[k, 12]
            p0 = log[k - 1, 21] * log[k - 1, 11] + log[k - 1, 22] * log[k - 1, 12]
            energy += 0.5 * (log[k, 0] - log[k - 1, 0]) * (p1 + p0)
    out[21] = energy if dc else math.nan
    out[22] = sat / n
    for j in range(out.shape[0]):
        if not math.isfinite(out[j]):
            out[j] = math.nan


@numba.njit(cache=True, error_model="numpy", parallel=True)
def _batch_kernel(z0, ref, ref_step, n_steps, substeps, period, continuous, a, b, c, phases, phase_steps,
                  pn_rows, cc_rows, noise_std, noise_seed, cpr, delay, dc, u_max, out, ok,
                  trace_every, traces):
    for i in numba.prange(z0.shape[0]):
        log = np.empty((n_steps + 1, _N_LOG))
        noise = np.zeros((n_steps + 1, 5))
        if noise_std[i].sum() > 0.0:
            draw_noise(noise_std[i], noise_seed[i], noise)
        z = z0[i].copy()
        rows = _run_kernel(z, ref, ref_step, n_steps, substeps, period, continuous, a, b, c,
                           phases[i], phase_steps[i], _phase_consts(pn_rows[i]),
                           _cc_from_row(cc_rows[i]), noise, cpr, delay, log)
        ok[i] = rows > 0
        log_metrics(log, abs(rows), rows > 0, dc, u_max[i], out[i])
        for j in range(traces.shape[1]):
            k = j * trace_every
            traces[i, j] = (math.hypot(log[k, 1] - log[k, 6], log[k, 2] - log[k, 7])
                            if k < abs(rows) else math.nan)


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
    traces = np.empty((n, n_steps // trace_every + 1 if trace_every else 0))
    d0 = first.disturbances
    _batch_kernel(z0, ref, ref_step, n_steps, substeps, period, kw["mode"] == "continuous", tab.a, tab.b, tab.c,
                  phases, phase_steps, pn_rows, cc_rows, noise_std, noise_seed,
                  int(d0.encoder_counts_per_rev or 0), min(int(d0.delay_samples), n_steps + 1),
                  first.plant.is_dc, u_max, out, ok, max(trace_every, 1), traces)
    result = {key: out[:, j] for j, key in enumerate(METRIC_KEYS)}
    result["ok"] = ok
    if trace_every:
        result["position_error_trace"] = traces
        result["trace_t_s"] = np.arange(traces.shape[1]) * trace_every * period
    return result
