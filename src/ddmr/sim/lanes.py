"""The batch engine's compiled kernels: many runs in parallel over the cores, keeping only
metrics; run by run through the single-run loop (:func:`batch_kernel`), or in groups of
:data:`LANES` runs whose every step is one loop over the lanes that compiles to SIMD code
(:func:`lanes_kernel`). :func:`ddmr.sim.batch.simulate_batch` drives them."""

from __future__ import annotations

import numpy as np

from .._jit import jit, jit_inline, njit, numba
from .._layout import kind_leaves, layout, strided_reader, unflatten
from ..control.backstepping import tracking_errors
from ..control.protocol import LOOPS
from ..control.tracking import LIMITED, N_CTRL_STATE, TrackingController
from ..model.motor import saturate
from ..model.plant import (ACTUATOR_DC, ENERGY, N_STATE, OMEGA, TAU_PEAK, TOTAL_LABELS, V, Plant, PlantConsts, peaks,
                           plant_rk4_step)
from .bundles import Phases, Sensing
from .disturbances import N_NOISE
from .loop import run_kernel
from .sample import (COLUMN, LOG_LABELS, advance_controller, delayed_commands, draw_noise, held_velocity, landed,
                     next_phase, phase_consts, run_diverged, sample_step)
from .streaming import N_ACC, metrics_add, metrics_finish, metrics_reset, position_error, series_metrics

_N_LOG = len(LOG_LABELS)


# columns of the log that the metrics read
_CT, _CXR, _CX, _CIR = COLUMN["t"], COLUMN["x_r"], COLUMN["x"], COLUMN["i_R"]


_CLIM, _CU, _CE, _CEN = (COLUMN["command_limited"], COLUMN["u_R"], COLUMN["e_x"], COLUMN["electrical_energy"])


_N_TOT = len(TOTAL_LABELS)


@njit(cache=True, error_model="numpy")
def log_metrics(log, n, period, dc, u_max, late_after, capture, landing, out):
    """:data:`METRIC_KEYS` of a completed log's ``n`` rows (:func:`ddmr.sim.streaming.series_metrics`
    on its columns); ``landing``: the control step at which each payload phase starts."""
    pe = np.empty(n)
    for k in range(n):
        pe[k] = position_error(log[k, _CXR], log[k, _CXR + 1], log[k, _CX], log[k, _CX + 1])
    c = np.ascontiguousarray      # (the columns as C-ordered arrays: the one signature run_metrics calls too)
    series_metrics(n, period, c(log[:, _CE]), c(log[:, _CE + 1]), c(log[:, _CE + 2]), pe, c(log[:, _CU]),
                   c(log[:, _CU + 1]), c(log[:, _CLIM]), dc, c(log[n - 1, _CEN:_CEN + _N_TOT]), u_max, late_after,
                   capture, landing, out)


@njit(cache=True, error_model="numpy", parallel=True)
def batch_kernel(ref, clock, tab, z0, phases, phase_steps, jumps, pn, cc, noise_std, noise_seed, u_max, windows,
                 cpr, delay, timing, dc, metrics, ok, trace_every, traces):
    """Any mode and integrator: each run (row ``i`` of the arrays, as the fields of
    :class:`~ddmr.sim.bundles.BatchRuns`) through :func:`ddmr.sim.loop.run_kernel`, its
    metrics, ``ok`` and traces into row ``i`` of ``out``, ``ok`` and ``traces`` (as
    :class:`~ddmr.sim.bundles.BatchOut`'s); the controller constants of run ``i`` are
    ``cc[i]``, flattened from ``RUN_CC0``'s type. (Arrays, not the bundles, where a parallel
    loop writes: numba loses the writes to a NamedTuple's arrays inside one, numba issues
    7135 and 10338; :func:`ddmr.sim.batch.simulate_batch` passes them by name.)"""
    pn_rows, cc_rows, out = pn, cc, metrics
    n_steps, period = clock.n_steps, clock.period
    for i in numba.prange(z0.shape[0]):
        log = np.empty((n_steps + 1, _N_LOG))
        noise = np.zeros((n_steps + 1, N_NOISE))
        if noise_std[i].sum() > 0.0:
            draw_noise(noise_std[i], noise_seed[i], noise)
        z = z0[i].copy()
        rows = run_kernel(z, ref, clock, tab, Phases(phases[i], phase_steps[i], jumps[i]), phase_consts(pn_rows[i]),
                          unflatten(cc_rows[i], 0, 1, RUN_CC0), Sensing(noise, cpr, delay, timing), log)
        ok[i] = rows > 0
        good = rows if rows > 0 else -rows - 1        # (a run that diverged: the samples before its blow-up row)
        if good > 0:
            log_metrics(log, good, period, dc, u_max[i], windows[i, 0], windows[i, 1], phase_steps[i], out[i])
        for j in range(traces.shape[1]):
            k = j * trace_every
            if k < abs(rows) - (0 if rows > 0 else 1):
                traces[i, j] = position_error(log[k, _CXR], log[k, _CXR + 1], log[k, _CX], log[k, _CX + 1])


# The SIMD path. A group of LANES runs keeps everything per run in one flat array ``w`` as
# ``w[row * LANES + lane]``: one buffer with constant offsets, so that LLVM proves the rows
# apart and vectorises each loop over the lanes. The rows, each block after the one before:
LANES = 16


MIN_LANE_RUNS = 4     # below this, one run at a time is cheaper than a group of LANES lanes


N_PC = len(PlantConsts._fields)


_W = layout(
    S=N_STATE,              # plant state
    U=2,                    # held command u_R, u_L
    PC=N_PC,               # plant constants of the current payload phase
    XC=N_CTRL_STATE,        # controller state
    PN=N_PC,               # the controller's nominal plant constants
    NZ=N_NOISE,             # this sample's measurement noise
    CNT=2,                  # previous encoder counts
    PE=1,                   # position error of this sample
    UMAX=1,                 # supply (or torque) limit of the run, for the saturation metric
    LIVE=1,                 # 1 while the run has not diverged
    BAD=1,                  # 1 where the state just left its bounds
    PHASE=1,                # the payload phase (0 before the first landing)
    WIN=2,                  # metric settings: late window start [s], capture radius [m]
    ACC=N_ACC,              # running metric sums
    TOT=N_STATE - ENERGY,   # the totals (energies, peaks) at this sample, for a run that then diverges
    CC=0)                   # controller constants, last: their size is the controller's


_S, _U, _PC, _XC, _PN, _NZ, _CNT, _PE, _UMAX, _LIVE, _BAD, _PHASE, _WIN, _ACC, _TOT, _CC = (
    _W[k] for k in ("S", "U", "PC", "XC", "PN", "NZ", "CNT", "PE", "UMAX", "LIVE", "BAD", "PHASE", "WIN",
                    "ACC", "TOT", "CC"))
assert _TOT == _ACC + N_ACC      # (a diverged lane's sums and totals are copied as one block)


# Templates of the tuples read from the lanes. ``CC0`` has the type of the controller
# constants of ddmr's own loops; the kernels for a user's loop are copies whose ``CC0``
# has that loop's type (:mod:`ddmr.sim.kernels`).
_PC0 = Plant().consts()


def lane_consts(cc):
    """The controller constants ``cc`` as the lanes read them: ddmr's own loops as
    :class:`ddmr.control.protocol.InlineLoops` (inlined into the lanes)."""
    return cc._replace(loop=LOOPS.inlined(cc.loop))


RUN_CC0 = TrackingController().consts(Plant())


CC0 = lane_consts(RUN_CC0)


_STATE = (0.0,) * N_STATE


_CTRL_STATE = (0.0,) * N_CTRL_STATE


_NOISE = (0.0,) * N_NOISE


@jit_inline
def _lane(w, row, l):
    return w[row * LANES + l]


# Readers of a lane's rows, generated from the templates (straight-line loads, which vectorise)
_read_state = strided_reader(_STATE, LANES, name="read_state")


_read_ctrl_state = strided_reader(_CTRL_STATE, LANES, name="read_ctrl_state")


_read_noise = strided_reader(_NOISE, LANES, name="read_noise")


_read_plant = strided_reader(_PC0, LANES, given=(0,), name="read_plant")


read_cc = strided_reader(CC0, LANES, given=kind_leaves(CC0), name="read_cc")


@jit_inline
def _lane_state(w, row, l):
    return _read_state(w, row * LANES + l)


@jit_inline
def _lane_controller_state(w, row, l):
    return _read_ctrl_state(w, row * LANES + l)


@jit_inline
def _lane_plant(w, row, l, actuator):
    """The plant constants of lane ``l`` (its actuator kind, the same in every lane, given)."""
    return _read_plant(w, row * LANES + l, actuator)


@jit_inline
def _lane_controller(w, row, l, kind, tkind):
    """The controller constants of lane ``l`` (its loop's and its tracking law's kinds, the
    same in every lane, given: a branch on them is then the same for all lanes)."""
    return read_cc(w, row * LANES + l, kind, tkind)


@jit_inline
def _set_rows(w, row, l, values):
    for j in range(values.shape[0]):
        w[(row + j) * LANES + l] = values[j]


@jit_inline
def _lanes_sample(w, queue, k, ref, cpr, period, delay, actuator, kind, tkind):
    """Every lane at sample ``k``: measurement, controller, the command through the delay
    ``queue`` (lane ``l``'s ring from row ``l (delay + 2)``; zero for a lane that diverged)
    into ``_U``, then the sample into the running metric sums, with that held command and
    the errors of the true pose."""
    t = k * period
    for l in range(LANES):
        s = _lane_state(w, _S, l)
        pn = _lane_plant(w, _PN, l, actuator)
        pc = _lane_plant(w, _PC, l, actuator)
        noise = _read_noise(w, _NZ * LANES + l)
        xc = _lane_controller_state(w, _XC, l)
        u_r, u_l, d, info, c_r, c_l = sample_step(s, k, noise, cpr, _lane(w, _CNT, l), _lane(w, _CNT + 1, l),
                                                  period, pn, pc, xc, ref, _lane_controller(w, _CC, l, kind, tkind))
        w[_CNT * LANES + l] = c_r
        w[(_CNT + 1) * LANES + l] = c_l
        advance_controller(w, _XC * LANES + l, LANES, xc, d, period)
        live = _lane(w, _LIVE, l)
        h_r, h_l, _, _ = delayed_commands(queue, l * (delay + 2), k, delay, 0.0, live * u_r, live * u_l)
        w[_U * LANES + l] = h_r
        w[(_U + 1) * LANES + l] = h_l
        w[(_S + V) * LANES + l], w[(_S + OMEGA) * LANES + l] = held_velocity(s[V], s[OMEGA], h_r, h_l, pc)
        _raise_peaks(w, l, peaks(s, h_r, h_l, pc))
        for j in range(N_STATE - ENERGY):
            w[(_TOT + j) * LANES + l] = w[(_S + ENERGY + j) * LANES + l]
        pe = position_error(ref[0], ref[1], s[0], s[1])
        w[_PE * LANES + l] = pe
        e_x, e_y, e_th = tracking_errors(s[0], s[1], s[2], ref)
        metrics_add(w, _ACC * LANES + l, LANES, k, t, e_x, e_y, e_th, pe,
                     saturate(h_r, pc.u_max), saturate(h_l, pc.u_max),
                     _lane(w, _UMAX, l), info[LIMITED], _lane(w, _PHASE, l), _lane(w, _WIN, l), _lane(w, _WIN + 1, l))


@jit_inline
def _raise_peaks(w, l, p):
    """Lane ``l``'s peaks raised to ``p`` = ``(|τ_R|, |τ_L|, |i_R|, |i_L|)`` (:func:`ddmr.model.plant.track_peaks`)."""
    for j in range(4):
        a = (_S + TAU_PEAK + j) * LANES + l
        w[a] = max(w[a], p[j])


@jit_inline
def _lanes_rk4(w, actuator, h):
    """One :func:`ddmr.model.plant.plant_rk4_step` of every lane, its peaks then raised."""
    for l in range(LANES):
        u_r, u_l = _lane(w, _U, l), _lane(w, _U + 1, l)
        pc = _lane_plant(w, _PC, l, actuator)
        r = plant_rk4_step(_lane_state(w, _S, l), u_r, u_l, pc, h)
        for j in range(N_STATE):
            w[(_S + j) * LANES + l] = r[j]
        _raise_peaks(w, l, peaks(r, u_r, u_l, pc))


@jit_inline
def _lanes_check(w):
    """``_BAD`` = 1 for every lane whose run left its bounds (:func:`ddmr.sim.sample.run_diverged`)."""
    for l in range(LANES):
        bad = run_diverged(_lane_state(w, _S, l), _lane(w, _XC, l))
        w[_BAD * LANES + l] = 1.0 if bad else 0.0


@jit
def _lanes_group(lo, nl, z0, ref, n_steps, substeps, period, actuator, kind, tkind, phases, phase_steps, jumps,
                 pn_rows, cc_rows, noise_std, noise_seed, cpr, delay, u_max, windows, out, ok, trace_every,
                 traces):
    """Runs ``lo .. lo + nl − 1`` (``nl <= LANES``) together; see :func:`lanes_kernel`."""
    h = period / substeps
    n_phase = phase_steps.shape[1]
    w = np.zeros((_CC + cc_rows.shape[1]) * LANES)
    phase = np.zeros(LANES, dtype=np.int64)
    queue = np.zeros((LANES * (delay + 2), 2))     # each lane's ring of commands (delayed_commands)
    frozen = np.zeros((LANES, 1 + N_ACC + N_STATE - ENERGY))    # a diverged lane's samples, sums, totals
    noisy = False
    for l in range(nl):
        noisy = noisy or noise_std[lo + l].sum() > 0.0
    noise = np.zeros((nl, n_steps + 1 if noisy else 1, N_NOISE))
    for l in range(LANES):
        i = lo + min(l, nl - 1)          # spare lanes copy a real run's constants and idle at rest
        _set_rows(w, _PC, l, phases[i, 0])
        _set_rows(w, _PN, l, pn_rows[i])
        _set_rows(w, _CC, l, cc_rows[i])
        _set_rows(w, _WIN, l, windows[i])
        w[_UMAX * LANES + l] = u_max[i]
        metrics_reset(w, _ACC * LANES + l, LANES)
        if l < nl:
            w[_LIVE * LANES + l] = 1.0
            _set_rows(w, _S, l, z0[i, :N_STATE])
            _set_rows(w, _XC, l, z0[i, N_STATE:])
            if noise_std[i].sum() > 0.0:
                draw_noise(noise_std[i], noise_seed[i], noise[l])
    next_event = 0                        # the next control step at which some lane's plant changes
    for k in range(n_steps + 1):
        if k >= next_event:
            next_event = n_steps + 2
            for l in range(nl):
                i = lo + l
                p = next_phase(phase[l], k, phase_steps[i])
                if p != phase[l]:           # (the lanes visit every sample: the phase starts at k)
                    phase[l] = p
                    _set_rows(w, _PC, l, phases[i, p])
                    w[_PHASE * LANES + l] = float(p)
                    w[(_S + V) * LANES + l], w[(_S + OMEGA) * LANES + l] = landed(
                        w[(_S + V) * LANES + l], w[(_S + OMEGA) * LANES + l], jumps[i, p])
                if phase[l] + 1 < n_phase:
                    next_event = min(next_event, phase_steps[i, phase[l] + 1])
        if noisy:
            for l in range(nl):
                _set_rows(w, _NZ, l, noise[l, k])
        r = ref[k]
        _lanes_sample(w, queue, k, (r[0], r[1], r[2], r[3], r[4], r[5], r[6]), cpr, period, delay, actuator, kind,
                      tkind)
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
                # its sums and totals of samples 0 .. k, for its metrics at the end (as the
                # single-run engine's of a run that diverged)
                frozen[l, 0] = k + 1
                for j in range(N_ACC + N_STATE - ENERGY):
                    frozen[l, 1 + j] = w[(_ACC + j) * LANES + l]
                w[_LIVE * LANES + l] = 0.0      # the lane idles at rest from now on
                for j in range(N_STATE):
                    w[(_S + j) * LANES + l] = 0.0
                for j in range(N_CTRL_STATE):
                    w[(_XC + j) * LANES + l] = 0.0
                w[_U * LANES + l] = 0.0
                w[(_U + 1) * LANES + l] = 0.0
                queue[l * (delay + 2):(l + 1) * (delay + 2)] = 0.0
    for l in range(nl):
        ok[lo + l] = w[_LIVE * LANES + l] > 0.0
        if ok[lo + l]:
            metrics_finish(w, _ACC * LANES + l, LANES, n_steps + 1, period, actuator == ACTUATOR_DC,
                            w, (_S + ENERGY) * LANES + l, LANES, phase_steps[lo + l], out[lo + l])
        else:
            metrics_finish(frozen[l], 1, 1, int(frozen[l, 0]), period, actuator == ACTUATOR_DC,
                           frozen[l], 1 + N_ACC, 1, phase_steps[lo + l], out[lo + l])


@njit(cache=True, error_model="numpy", parallel=True)
def lanes_kernel(ref, n_steps, substeps, period, actuator, kind, tkind, z0, phases, phase_steps, jumps, pn, cc,
                 noise_std, noise_seed, cpr, delay, u_max, windows, metrics, ok, trace_every, traces):
    """Sampled mode, RK4, one velocity loop: groups of LANES runs in parallel over the cores.
    Each step of a group (measurement and controller, metrics, RK4 substeps) is one loop
    over its lanes that compiles to SIMD code; the functions are the single-run engine's.
    The arrays are the fields of :class:`~ddmr.sim.bundles.BatchRuns` and
    :class:`~ddmr.sim.bundles.BatchOut` (as in :func:`batch_kernel`)."""
    pn_rows, cc_rows, out = pn, cc, metrics
    n = z0.shape[0]
    for g in numba.prange((n + LANES - 1) // LANES):
        _lanes_group(g * LANES, min(LANES, n - g * LANES), z0, ref, n_steps, substeps, period, actuator,
                     kind, tkind, phases, phase_steps, jumps, pn_rows, cc_rows, noise_std, noise_seed, cpr, delay,
                     u_max, windows, out, ok, trace_every, traces)
