"""Many runs at once, in parallel over the cores, keeping only metrics.

Each run has its own plant (with payload phases), nominal model, controller constants,
initial state and noise seed; they share the reference, the timing and the integrator.

* Sampled mode with RK4 (the usual sweep) runs :data:`LANES` runs together, each step of
  the loop (measurement, controller, metrics; each RK4 substep) once for all of them, in
  code that compiles to SIMD instructions: the equations are written on scalars
  (:func:`ddmr.model.plant.plant_rk4_step`, :func:`ddmr.control.tracking.controller_law`)
  with vectorisable sin/cos (:mod:`ddmr._vecmath`). The metrics are summed as the runs
  go, so memory does not grow with the duration.
* Any other mode or integrator, and batches of fewer than :data:`MIN_LANE_RUNS` runs of a
  velocity loop, go run by run through :func:`ddmr.sim.engine._run_kernel`, the
  single-run loop, logging into a per-run buffer reduced to :data:`METRIC_KEYS`.

Either way every equation is the single-run engine's own function, so a run of the batch
equals the same run of :func:`ddmr.simulate` bit for bit (``tests/sim/test_batch.py``).
A run that diverged has ``ok`` False and NaN metrics.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np

from .._jit import jit, jit_inline
from .._vecmath import fmax
from ..control.tracking import N_CTRL_STATE, ControllerConsts, controller_law
from ..model.motor import saturate
from ..model.plant import (ACTUATOR_DC, COPPER, ENERGY, N_MEASURED, N_STATE, OMEGA, V, PlantConsts,
                           plant_rk4_step, wheel_drive_torques)
from ..control.backstepping import tracking_errors
from .engine import (_LOG_LABELS, COLUMN, _diverged, _phase_consts, _run_kernel, draw_noise, measured,
                     reference_grid, run_inputs)
from .integrators import get_integrator
from .windows import MAX_LANDINGS, MetricSettings

METRIC_KEYS = ("e_x_iae", "e_x_ise", "e_x_itae", "e_x_rms", "e_x_max",
               "e_y_iae", "e_y_ise", "e_y_itae", "e_y_rms", "e_y_max",
               "e_theta_iae", "e_theta_ise", "e_theta_itae", "e_theta_rms", "e_theta_max",
               "max_position_error_late_m", "capture_time_s",
               "tau_R_peak_nm", "tau_R_rms_nm", "tau_L_peak_nm", "tau_L_rms_nm",
               "electrical_energy_j", "supply_saturated_fraction",
               "copper_loss_j", "command_limited_fraction", "control_total_variation_v_per_s") + tuple(
    f"payload{p}_{k}" for p in range(1, MAX_LANDINGS + 1) for k in ("max_position_error_m", "recovery_time_s"))
_N_LOG = len(_LOG_LABELS)
# columns of the log that the metrics read
_CT, _CXR, _CX, _CIR = COLUMN["t"], COLUMN["x_r"], COLUMN["x"], COLUMN["i_R"]
_CLIM, _CU, _CTAU, _CE, _CEN = (COLUMN["command_limited"], COLUMN["u_R"], COLUMN["tau_R"], COLUMN["e_x"],
                                COLUMN["electrical_energy"])


@numba.njit(cache=True, error_model="numpy")
def _cc_from_row(r):
    return ControllerConsts(int(r[0]), r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8], r[9], r[10],
                            r[11], r[12], r[13], r[14], r[15], r[16], r[17], r[18], r[19], r[20],
                            r[21], r[22], r[23], r[24], r[25], r[26], r[27], r[28], r[29], r[30])


# Running sums of one run's metrics: ``acc[base + j * stride]`` for row j below.
_A_ERR = 0          # per error (3): IAE, ISE, ITAE, Σe², max|e|
_A_EPREV = 15       # the previous sample's errors (3)
_A_LATE = 18        # largest position error in the late window [m] (-1: none yet)
_A_OUT = 19         # last sample outside the capture radius (-1: none)
_A_TAU = 20         # peak |τ_R|, |τ_L| (2), then Σ τ_R², Σ τ_L² (2)
_A_SAT = 24         # samples at the supply limit
_A_LIM = 25         # samples in the command limiter
_A_TV = 26          # Σ |Δu_R| + |Δu_L|
_A_UPREV = 27       # the previous sample's u_R, u_L (2)
_A_TPREV = 29       # the previous sample's time
_A_WIN = 30         # per landing window (MAX_LANDINGS): largest position error, last sample outside
N_ACC = _A_WIN + 2 * MAX_LANDINGS


@jit_inline
def _metrics_reset(acc, base, stride):
    for j in range(N_ACC):
        acc[base + j * stride] = 0.0
    acc[base + _A_LATE * stride] = -1.0
    acc[base + _A_OUT * stride] = -1.0
    for j in range(MAX_LANDINGS):
        acc[base + (_A_WIN + 2 * j) * stride] = -1.0
        acc[base + (_A_WIN + 2 * j + 1) * stride] = -1.0


@jit_inline
def _error_add(acc, base, stride, m, k, e, t, t_prev):
    a = base + 5 * m * stride
    ep = acc[base + (_A_EPREV + m) * stride]
    acc[a + 3 * stride] += e * e
    acc[a + 4 * stride] = fmax(acc[a + 4 * stride], abs(e))
    if k > 0:
        dt = t - t_prev
        acc[a] += 0.5 * dt * (abs(e) + abs(ep))
        acc[a + stride] += 0.5 * dt * (e * e + ep * ep)
        acc[a + 2 * stride] += 0.5 * dt * (t * abs(e) + t_prev * abs(ep))
    acc[base + (_A_EPREV + m) * stride] = e


@jit_inline
def _metrics_add(acc, base, stride, k, t, e_x, e_y, e_th, pos_err, u_r, u_l, tau_r, tau_l, u_max,
                 limited, phase, late_after, capture):
    """Add logged sample ``k`` (time ``t`` [s], payload phase ``phase``: 0 before the first
    landing) to a run's running sums, the N_ACC values ``acc[base + j * stride]`` (rows
    ``_A_*``). ``e_*`` are the true-pose errors, ``u_*`` the applied (saturated) inputs.
    Branch-free where it matters, so that a loop over runs vectorises."""
    t_prev = acc[base + _A_TPREV * stride]
    _error_add(acc, base, stride, 0, k, e_x, t, t_prev)
    _error_add(acc, base, stride, 1, k, e_y, t, t_prev)
    _error_add(acc, base, stride, 2, k, e_th, t, t_prev)
    late = acc[base + _A_LATE * stride]
    acc[base + _A_LATE * stride] = pos_err if (t >= late_after - 1e-9 and pos_err > late) else late
    outside = pos_err >= capture
    last_out = acc[base + _A_OUT * stride]
    acc[base + _A_OUT * stride] = float(k) if outside else last_out
    acc[base + _A_TAU * stride] = fmax(acc[base + _A_TAU * stride], abs(tau_r))
    acc[base + (_A_TAU + 1) * stride] = fmax(acc[base + (_A_TAU + 1) * stride], abs(tau_l))
    acc[base + (_A_TAU + 2) * stride] += tau_r * tau_r
    acc[base + (_A_TAU + 3) * stride] += tau_l * tau_l
    acc[base + _A_SAT * stride] += 1.0 if fmax(abs(u_r), abs(u_l)) >= u_max * (1.0 - 1e-9) else 0.0
    acc[base + _A_LIM * stride] += limited
    if k > 0:
        acc[base + _A_TV * stride] += (abs(u_r - acc[base + _A_UPREV * stride])
                                       + abs(u_l - acc[base + (_A_UPREV + 1) * stride]))
    acc[base + _A_UPREV * stride] = u_r
    acc[base + (_A_UPREV + 1) * stride] = u_l
    for j in range(MAX_LANDINGS):
        here = phase == j + 1.0
        a = base + (_A_WIN + 2 * j) * stride
        top = acc[a]
        acc[a] = pos_err if (here and pos_err > top) else top
        last = acc[a + stride]
        acc[a + stride] = float(k) if (here and outside) else last
    acc[base + _A_TPREV * stride] = t


@jit_inline
def _metrics_finish(acc, base, stride, n, period, dc, energy, copper, landing, out):
    """:data:`METRIC_KEYS` of a completed run of ``n`` samples into ``out``; NaN for none.
    ``energy``, ``copper``: the run's final energy states [J]; ``landing``: the control
    step of each payload phase (``landing[0] = 0``; unused entries > n)."""
    for m in range(3):
        for j in range(3):
            out[5 * m + j] = acc[base + (5 * m + j) * stride]
        out[5 * m + 3] = math.sqrt(acc[base + (5 * m + 3) * stride] / n)
        out[5 * m + 4] = acc[base + (5 * m + 4) * stride]
    late = acc[base + _A_LATE * stride]
    out[15] = late if late >= 0.0 else math.nan
    last_out = int(acc[base + _A_OUT * stride])
    out[16] = math.nan if last_out == n - 1 else (last_out + 1) * period
    out[17] = acc[base + _A_TAU * stride]
    out[18] = math.sqrt(acc[base + (_A_TAU + 2) * stride] / n)
    out[19] = acc[base + (_A_TAU + 1) * stride]
    out[20] = math.sqrt(acc[base + (_A_TAU + 3) * stride] / n)
    out[21] = energy if dc else math.nan
    out[22] = acc[base + _A_SAT * stride] / n
    out[23] = copper if dc else math.nan
    out[24] = acc[base + _A_LIM * stride] / n
    span = (n - 1) * period
    out[25] = 0.5 * acc[base + _A_TV * stride] / span if span > 0.0 else math.nan
    for j in range(MAX_LANDINGS):
        out[26 + 2 * j] = math.nan
        out[27 + 2 * j] = math.nan
        if j + 1 < landing.shape[0] and landing[j + 1] < n:
            first = landing[j + 1]
            end = min(n, landing[j + 2]) if j + 2 < landing.shape[0] else n
            out[26 + 2 * j] = acc[base + (_A_WIN + 2 * j) * stride]
            last = int(acc[base + (_A_WIN + 2 * j + 1) * stride])
            if last < first:
                out[27 + 2 * j] = 0.0
            elif last < end - 1:
                out[27 + 2 * j] = (last + 1 - first) * period
    for j in range(out.shape[0]):
        if not math.isfinite(out[j]):
            out[j] = math.nan


@jit_inline
def position_error(x_r, y_r, x, y):
    """``|(x_r − x, y_r − y)|`` [m] (``sqrt``, not ``hypot``: it vectorises)."""
    dx = x_r - x
    dy = y_r - y
    return math.sqrt(dx * dx + dy * dy)


@numba.njit(cache=True, error_model="numpy")
def log_metrics(log, n, period, dc, u_max, late_after, capture, landing, out):
    """:data:`METRIC_KEYS` of a completed log's ``n`` rows, as
    :func:`ddmr.analysis.metrics.run_metrics` computes them (trapezoid rule); ``landing``:
    the control step at which each payload phase starts (``landing[0] = 0``)."""
    acc = np.empty(N_ACC)
    _metrics_reset(acc, 0, 1)
    phase = 0
    for k in range(n):
        while phase + 1 < landing.shape[0] and k >= landing[phase + 1]:
            phase += 1
        r = log[k]
        _metrics_add(acc, 0, 1, k, r[_CT], r[_CE], r[_CE + 1], r[_CE + 2],
                     position_error(r[_CXR], r[_CXR + 1], r[_CX], r[_CX + 1]),
                     r[_CU], r[_CU + 1], r[_CTAU], r[_CTAU + 1], u_max, r[_CLIM], float(phase), late_after, capture)
    _metrics_finish(acc, 0, 1, n, period, dc, log[n - 1, _CEN], log[n - 1, _CEN + 1], landing, out)


@numba.njit(cache=True, error_model="numpy", parallel=True)
def _batch_kernel(z0, ref, ref_step, n_steps, substeps, period, continuous, a, b, c, phases, phase_steps,
                  jumps, pn_rows, cc_rows, noise_std, noise_seed, cpr, delay, dc, u_max, windows, out, ok,
                  trace_every, traces):
    """Any mode and integrator: each run through :func:`ddmr.sim.engine._run_kernel`."""
    for i in numba.prange(z0.shape[0]):
        log = np.empty((n_steps + 1, _N_LOG))
        noise = np.zeros((n_steps + 1, 5))
        if noise_std[i].sum() > 0.0:
            draw_noise(noise_std[i], noise_seed[i], noise)
        z = z0[i].copy()
        rows = _run_kernel(z, ref, ref_step, n_steps, substeps, period, continuous, a, b, c,
                           phases[i], phase_steps[i], jumps[i], _phase_consts(pn_rows[i]),
                           _cc_from_row(cc_rows[i]), noise, cpr, delay, log)
        ok[i] = rows > 0
        if rows > 0:
            log_metrics(log, rows, period, dc, u_max[i], windows[i, 0], windows[i, 1], phase_steps[i], out[i])
        for j in range(traces.shape[1]):
            k = j * trace_every
            if k < abs(rows) - (0 if rows > 0 else 1):
                traces[i, j] = position_error(log[k, _CXR], log[k, _CXR + 1], log[k, _CX], log[k, _CX + 1])


# The SIMD path. A group of LANES runs keeps everything per run in one flat array ``w`` as
# ``w[row * LANES + lane]``: one buffer with constant offsets, so that LLVM proves the rows
# apart and vectorises each loop over the lanes. The rows, each block after the one before:
LANES = 16
MIN_LANE_RUNS = 4     # below this, one run at a time is cheaper than a group of LANES lanes
_N_PC = len(PlantConsts._fields)
_N_CC = len(ControllerConsts._fields)
_S = 0                        # plant state (N_STATE)
_U = _S + N_STATE             # held command u_R, u_L (2)
_PC = _U + 2                  # plant constants of the current payload phase (_N_PC)
_XC = _PC + _N_PC             # controller state (N_CTRL_STATE)
_PN = _XC + N_CTRL_STATE      # the controller's nominal plant constants (_N_PC)
_CC = _PN + _N_PC             # controller constants (_N_CC; the loop kind is passed, not read)
_NZ = _CC + _N_CC             # this sample's measurement noise (5)
_CNT = _NZ + 5                # previous encoder counts (2)
_PE = _CNT + 2                # position error of this sample
_UMAX = _PE + 1               # supply (or torque) limit of the run, for the saturation metric
_LIVE = _UMAX + 1             # 1 while the run has not diverged
_BAD = _LIVE + 1              # 1 where the state just left its bounds
_CMD = _BAD + 1               # this sample's raw command, before the delay queue (2)
_PHASE = _CMD + 2             # the payload phase (0 before the first landing)
_WIN = _PHASE + 1             # metric settings: late window start [s], capture radius [m]
_ACC = _WIN + 2               # running metric sums (N_ACC)
_W_ROWS = _ACC + N_ACC


@jit_inline
def _lane(w, row, l):
    return w[row * LANES + l]


@jit_inline
def _lane_state(w, row, l):
    b = row * LANES + l
    return (w[b], w[b + LANES], w[b + 2 * LANES], w[b + 3 * LANES], w[b + 4 * LANES],
            w[b + 5 * LANES], w[b + 6 * LANES], w[b + 7 * LANES], w[b + 8 * LANES], w[b + 9 * LANES])


@jit_inline
def _lane_controller_state(w, row, l):
    b = row * LANES + l
    return (w[b], w[b + LANES], w[b + 2 * LANES], w[b + 3 * LANES],
            w[b + 4 * LANES], w[b + 5 * LANES], w[b + 6 * LANES], w[b + 7 * LANES])


@jit_inline
def _lane_plant(w, row, l, actuator):
    b = row * LANES + l
    return PlantConsts(actuator, w[b + LANES], w[b + 2 * LANES], w[b + 3 * LANES], w[b + 4 * LANES],
                       w[b + 5 * LANES], w[b + 6 * LANES], w[b + 7 * LANES], w[b + 8 * LANES],
                       w[b + 9 * LANES], w[b + 10 * LANES], w[b + 11 * LANES])


@jit_inline
def _lane_controller(w, row, l, loop):
    b = row * LANES + l
    return ControllerConsts(
        loop, w[b + LANES], w[b + 2 * LANES], w[b + 3 * LANES], w[b + 4 * LANES], w[b + 5 * LANES],
        w[b + 6 * LANES], w[b + 7 * LANES], w[b + 8 * LANES], w[b + 9 * LANES], w[b + 10 * LANES],
        w[b + 11 * LANES], w[b + 12 * LANES], w[b + 13 * LANES], w[b + 14 * LANES], w[b + 15 * LANES],
        w[b + 16 * LANES], w[b + 17 * LANES], w[b + 18 * LANES], w[b + 19 * LANES], w[b + 20 * LANES],
        w[b + 21 * LANES], w[b + 22 * LANES], w[b + 23 * LANES], w[b + 24 * LANES], w[b + 25 * LANES],
        w[b + 26 * LANES], w[b + 27 * LANES], w[b + 28 * LANES], w[b + 29 * LANES], w[b + 30 * LANES])


@jit_inline
def _set_rows(w, row, l, values):
    for j in range(values.shape[0]):
        w[(row + j) * LANES + l] = values[j]


@jit_inline
def _lanes_sample(w, k, ref, cpr, period, delay, actuator, loop):
    """Every lane at sample ``k``: measurement, controller (the command into ``_CMD``, and
    into ``_U`` at once without delay; zero for a lane that diverged), then the sample into
    the running metric sums, with the held command of ``_U`` and the errors of the true pose."""
    t = k * period
    for l in range(LANES):
        s = _lane_state(w, _S, l)
        pn = _lane_plant(w, _PN, l, actuator)
        pc = _lane_plant(w, _PC, l, actuator)
        noise = (_lane(w, _NZ, l), _lane(w, _NZ + 1, l), _lane(w, _NZ + 2, l),
                 _lane(w, _NZ + 3, l), _lane(w, _NZ + 4, l))
        m = measured(s, k, noise, cpr, _lane(w, _CNT, l), _lane(w, _CNT + 1, l), period, pn, pc)
        xc = _lane_controller_state(w, _XC, l)
        u_r, u_l, d, info = controller_law((m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7]), xc,
                                           ref, _lane_controller(w, _CC, l, loop), pn)
        w[_CNT * LANES + l] = m[8]
        w[(_CNT + 1) * LANES + l] = m[9]
        for j in range(N_CTRL_STATE):
            w[(_XC + j) * LANES + l] = xc[j] + period * d[j]
        live = _lane(w, _LIVE, l)
        w[_CMD * LANES + l] = live * u_r
        w[(_CMD + 1) * LANES + l] = live * u_l
        if delay == 0:
            w[_U * LANES + l] = live * u_r
            w[(_U + 1) * LANES + l] = live * u_l
        h_r = _lane(w, _U, l)
        h_l = _lane(w, _U + 1, l)
        tau_r, tau_l = wheel_drive_torques(s[5], s[6], h_r, h_l, pc)
        pe = position_error(ref[0], ref[1], s[0], s[1])
        w[_PE * LANES + l] = pe
        e_x, e_y, e_th = tracking_errors(s[0], s[1], s[2], ref)
        _metrics_add(w, _ACC * LANES + l, LANES, k, t, e_x, e_y, e_th, pe,
                     saturate(h_r, pc.u_max), saturate(h_l, pc.u_max), tau_r, tau_l,
                     _lane(w, _UMAX, l), info[8], _lane(w, _PHASE, l), _lane(w, _WIN, l), _lane(w, _WIN + 1, l))


@jit_inline
def _lanes_rk4(w, actuator, h):
    """One :func:`ddmr.model.plant.plant_rk4_step` of every lane."""
    for l in range(LANES):
        r = plant_rk4_step(_lane_state(w, _S, l), _lane(w, _U, l), _lane(w, _U + 1, l),
                           _lane_plant(w, _PC, l, actuator), h)
        for j in range(N_STATE):
            w[(_S + j) * LANES + l] = r[j]


@jit_inline
def _lanes_check(w):
    """``_BAD`` = 1 for every lane whose state left its bounds (:func:`ddmr.sim.engine._diverged`)."""
    for l in range(LANES):
        bad = _diverged(_lane_state(w, _S, l)) or not math.isfinite(_lane(w, _XC, l))
        w[_BAD * LANES + l] = 1.0 if bad else 0.0


@jit
def _lanes_group(lo, nl, z0, ref, n_steps, substeps, period, actuator, loop, phases, phase_steps, jumps,
                 pn_rows, cc_rows, noise_std, noise_seed, cpr, delay, u_max, windows, out, ok, trace_every,
                 traces):
    """Runs ``lo .. lo + nl − 1`` (``nl <= LANES``) together; see :func:`_lanes_kernel`."""
    h = period / substeps
    n_phase = phase_steps.shape[1]
    w = np.zeros(_W_ROWS * LANES)
    phase = np.zeros(LANES, dtype=np.int64)
    queue = np.zeros((LANES, delay + 1, 2))
    noisy = False
    for l in range(nl):
        noisy = noisy or noise_std[lo + l].sum() > 0.0
    noise = np.zeros((nl, n_steps + 1 if noisy else 1, 5))
    for l in range(LANES):
        i = lo + min(l, nl - 1)          # spare lanes copy a real run's constants and idle at rest
        _set_rows(w, _PC, l, phases[i, 0])
        _set_rows(w, _PN, l, pn_rows[i])
        _set_rows(w, _CC, l, cc_rows[i])
        _set_rows(w, _WIN, l, windows[i])
        w[_UMAX * LANES + l] = u_max[i]
        _metrics_reset(w, _ACC * LANES + l, LANES)
        if l < nl:
            w[_LIVE * LANES + l] = 1.0
            _set_rows(w, _S, l, z0[i, :N_STATE])
            _set_rows(w, _XC, l, z0[i, N_STATE:])
            if noise_std[i].sum() > 0.0:
                draw_noise(noise_std[i], noise_seed[i], noise[l])
    next_phase = 0                        # the next control step at which some lane's plant changes
    for k in range(n_steps + 1):
        if k >= next_phase:
            next_phase = n_steps + 2
            for l in range(nl):
                i = lo + l
                while phase[l] + 1 < n_phase and k >= phase_steps[i, phase[l] + 1]:
                    phase[l] += 1
                    _set_rows(w, _PC, l, phases[i, phase[l]])
                    w[_PHASE * LANES + l] = float(phase[l])
                    w[(_S + V) * LANES + l] *= jumps[i, phase[l], 0]        # a landing from rest
                    w[(_S + OMEGA) * LANES + l] *= jumps[i, phase[l], 1]
                if phase[l] + 1 < n_phase:
                    next_phase = min(next_phase, phase_steps[i, phase[l] + 1])
        if noisy:
            for l in range(nl):
                _set_rows(w, _NZ, l, noise[l, k])
        if delay > 0:        # the held command was computed `delay` samples ago (as _run_kernel's queue)
            slot_out = (k - delay) % (delay + 1)
            for l in range(LANES):
                w[_U * LANES + l] = queue[l, slot_out, 0] if k >= delay else 0.0
                w[(_U + 1) * LANES + l] = queue[l, slot_out, 1] if k >= delay else 0.0
        r = ref[k]
        _lanes_sample(w, k, (r[0], r[1], r[2], r[3], r[4], r[5], r[6]), cpr, period, delay, actuator, loop)
        if delay > 0:
            slot_in = k % (delay + 1)
            for l in range(LANES):
                queue[l, slot_in, 0] = w[_CMD * LANES + l]
                queue[l, slot_in, 1] = w[(_CMD + 1) * LANES + l]
        if k % trace_every == 0 and k // trace_every < traces.shape[1]:
            for l in range(nl):
                if w[_LIVE * LANES + l] > 0.0:
                    traces[lo + l, k // trace_every] = w[_PE * LANES + l]
        if k == n_steps:
            break
        for _ in range(substeps):
            _lanes_rk4(w, actuator, h)
        _lanes_check(w)
        for l in range(nl):
            if w[_LIVE * LANES + l] > 0.0 and w[_BAD * LANES + l] > 0.0:
                w[_LIVE * LANES + l] = 0.0      # no metrics; the lane idles at rest from now on
                for j in range(N_STATE):
                    w[(_S + j) * LANES + l] = 0.0
                for j in range(N_CTRL_STATE):
                    w[(_XC + j) * LANES + l] = 0.0
                w[_U * LANES + l] = 0.0
                w[(_U + 1) * LANES + l] = 0.0
                queue[l] = 0.0
    for l in range(nl):
        ok[lo + l] = w[_LIVE * LANES + l] > 0.0
        if ok[lo + l]:
            _metrics_finish(w, _ACC * LANES + l, LANES, n_steps + 1, period, actuator == ACTUATOR_DC,
                            _lane(w, _S + ENERGY, l), _lane(w, _S + COPPER, l), phase_steps[lo + l], out[lo + l])


@numba.njit(cache=True, error_model="numpy", parallel=True)
def _lanes_kernel(z0, ref, n_steps, substeps, period, actuator, loop, phases, phase_steps, jumps, pn_rows,
                  cc_rows, noise_std, noise_seed, cpr, delay, u_max, windows, out, ok, trace_every, traces):
    """Sampled mode, RK4, one velocity loop: groups of LANES runs in parallel over the cores.
    Each step of a group (measurement and controller, metrics, RK4 substeps) is one loop
    over its lanes that compiles to SIMD code; the functions are the single-run engine's."""
    n = z0.shape[0]
    for g in numba.prange((n + LANES - 1) // LANES):
        _lanes_group(g * LANES, min(LANES, n - g * LANES), z0, ref, n_steps, substeps, period, actuator,
                     loop, phases, phase_steps, jumps, pn_rows, cc_rows, noise_std, noise_seed, cpr, delay,
                     u_max, windows, out, ok, trace_every, traces)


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
        exist, e.g. no capture, and every metric of a run that diverged) and ``"ok"``:
        bool (N,), False where a run diverged.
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
    jumps = np.ones((n, n_phase, 2))
    for i, r in enumerate(runs):
        phase_steps[i, :r.phases.shape[0]] = r.phase_steps
        phases[i] = r.phases[-1]
        phases[i, :r.phases.shape[0]] = r.phases
        jumps[i, :r.phases.shape[0]] = r.jumps
    windows = np.array([[m.late_after_s, m.capture_radius_m]
                        for m in (getattr(s, "metrics", None) or MetricSettings() for s in specs)], dtype=float)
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
    every = max(trace_every, 1)
    per_run = np.ones(n, dtype=np.bool_)
    if kw["mode"] == "sampled" and kw["integrator"] == "rk4":
        for loop in np.unique(cc_rows[:, 0]):         # one velocity loop per kernel call
            idx = np.flatnonzero(cc_rows[:, 0] == loop)
            if idx.size < MIN_LANE_RUNS:
                continue                              # fewer runs than pay for a group's lanes
            per_run[idx] = False
            o, f, tr = out[idx], ok[idx], traces[idx]
            _lanes_kernel(z0[idx], ref, n_steps, substeps, period, int(phases[0, 0, 0]), int(loop),
                          phases[idx], phase_steps[idx], jumps[idx], pn_rows[idx], cc_rows[idx], noise_std[idx],
                          noise_seed[idx], cpr, delay, u_max[idx], windows[idx], o, f, every, tr)
            out[idx], ok[idx], traces[idx] = o, f, tr
    if per_run.any():
        idx = np.flatnonzero(per_run)
        o, f, tr = out[idx], ok[idx], traces[idx]
        _batch_kernel(z0[idx], ref, ref_step, n_steps, substeps, period, kw["mode"] == "continuous",
                      tab.a, tab.b, tab.c, phases[idx], phase_steps[idx], jumps[idx],
                      pn_rows[idx], cc_rows[idx], noise_std[idx], noise_seed[idx], cpr, delay,
                      first.plant.is_dc, u_max[idx], windows[idx], o, f, every, tr)
        out[idx], ok[idx], traces[idx] = o, f, tr
    result = {key: out[:, j] for j, key in enumerate(METRIC_KEYS)}
    result["ok"] = ok
    if trace_every:
        result["position_error_trace"] = traces
        result["trace_t_s"] = np.arange(traces.shape[1]) * trace_every * period
    return result
