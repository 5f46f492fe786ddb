"""The single-run loop, compiled: control samples of one robot (:func:`run_segment`), in
sampled mode (the command held over ``substeps`` plant steps, the controller's states by
forward Euler) or continuous mode (plant and controller one ODE), with the delays, the
payload phases and the plant-rate log. Its per-sample parts are :mod:`ddmr.sim.sample`'s.
"""

from __future__ import annotations

import numpy as np

from .._jit import jit, jit_inline
from ..control.tracking import N_CTRL_STATE, N_INFO
from ..model.plant import N_MEASURED, N_STATE, OMEGA, V, plant_rhs, track_peaks
from .disturbances import N_NOISE
from .integrators import rk_combine, rk_update
from .bundles import Carry
from .sample import (advance_controller, delayed_commands, fine_row, held_velocity, land, log_blowup, log_sample,
                     measurement_buffer, next_phase, phase_consts, plant_step, run_diverged, sample_step)
from .signals import FINE_LABELS


@jit_inline
def _closed_loop_step(z, ref, ref_base, pc, pn, cc, h, a, b, c, stages, tmp, dxc, info, u, no_noise, no_counts):
    """One explicit RK step of plant + controller (continuous mode); updates ``z`` in place.
    The controller sees the true state at every stage (:func:`_sample` without noise or
    encoders: the one compiled controller of the single-run loop)."""
    n_st = b.shape[0]
    nz = N_STATE + N_CTRL_STATE
    zero = np.int64(0)      # sample 0, no encoder: typed int64 as in run_segment's call (a literal 0
    for i in range(n_st):   # would compile _sample a second time, for Literal[int](0))
        rk_combine(z, h, a[i], stages, i, nz, tmp)
        u[0], u[1] = _sample(tmp[:N_STATE], zero, no_noise, zero, no_counts, h, pn, pc, tmp[N_STATE:],
                             ref[ref_base + int(round(2.0 * c[i]))], cc, dxc, info)
        _closed_loop_rates(tmp, u, pc, dxc, stages[i])
    _closed_loop_update(z, h, b, stages, u, pc)


@jit
def _closed_loop_rates(zs, u, pc, dxc, out):
    """The rates of plant + controller at a stage: the plant's at the stage's state ``zs`` and
    input ``u``, the controller's ``dxc``, into ``out`` (compiled once for every law)."""
    plant_rhs(zs[:N_STATE], u, pc, out[:N_STATE])
    for m in range(N_CTRL_STATE):
        out[N_STATE + m] = dxc[m]


@jit
def _closed_loop_update(z, h, b, stages, u, pc):
    """The step's update of ``z`` from its stages, and the peaks at its end."""
    rk_update(z, h, b, stages, N_STATE + N_CTRL_STATE)
    track_peaks(z, u[0], u[1], pc)


@jit
def _sample(s, k, noise, cpr, counts, period, pn, pc, xc, ref, cc, dxc, info):
    """:func:`sample_step` for the single-run loop, compiled once on its own and called at
    each sample and at each stage of the continuous mode (not inlined: the laws are compiled
    once, not once per place that evaluates them, which took a third off the cold compile;
    a call costs nothing measurable next to a sample, ``benchmarks/bench_core.py``). Writes
    the rates into ``dxc``, the info into ``info``, the counts into ``counts`` (2,); returns
    ``(u_R, u_L)``."""
    u_r, u_l, d, inf, c_r, c_l = sample_step(s, k, noise, cpr, counts[0], counts[1], period, pn, pc, xc, ref, cc)
    for j in range(N_CTRL_STATE):
        dxc[j] = d[j]
    for j in range(N_INFO):
        info[j] = inf[j]
    counts[0] = c_r
    counts[1] = c_l
    return u_r, u_l


# The two integrations of one control period, each compiled once on its own (not inlined into
# run_segment, as _sample is not): numba's inlining re-analyses the whole caller after each
# inlined call, so one large function compiles in more than the sum of its parts. A call per
# period costs nothing measurable next to the period's RK stages (benchmarks/bench_batch.py, the
# same day: 40 ms per single run, against 44 ms with them inlined).
@jit
def _plant_period(s, u, pc, h, a, b, stages, tmp, substeps, fine, row0):
    """``substeps`` RK steps of ``h`` of the plant alone, the input ``u`` held (sampled mode);
    each step's end into ``fine[row0 + j]`` when the plant's rate is logged (``fine`` has
    more than one row)."""
    for j in range(substeps):
        plant_step(s, u, pc, h, a, b, stages, tmp)
        if fine.shape[0] > 1:
            fine_row(fine[row0 + j], (row0 + j) * h, s, u, pc)


@jit
def _plant_period_events(s, u, u_next, t_switch, t_capture, capture, pc, h, a, b, stages, tmp, substeps, fine,
                         row0):
    """:func:`_plant_period` with events inside the period: at ``t_switch`` [s] after the
    sample (< 0: none) the held input becomes ``u_next`` (a fractional actuation delay); at
    ``t_capture`` (< 0: none) the first N_MEASURED entries of the state are copied into
    ``capture`` (what a delayed measurement will return). A step that an event falls inside
    is split there; the others are the usual steps of ``h``."""
    cur = u.copy()
    times = np.empty(2)
    kinds = np.empty(2, dtype=np.int64)
    n_ev = 0
    for t_ev, kind in ((t_switch, 0), (t_capture, 1)):
        if t_ev >= 0.0:
            j = n_ev
            while j > 0 and times[j - 1] > t_ev:      # (two at most: keep them in time order)
                times[j] = times[j - 1]
                kinds[j] = kinds[j - 1]
                j -= 1
            times[j] = t_ev
            kinds[j] = kind
            n_ev += 1
    ev = 0
    tol = 1e-12 * h
    for j in range(substeps):
        t0 = j * h
        t1 = (j + 1) * h
        if ev >= n_ev or times[ev] >= t1 - tol:
            plant_step(s, cur, pc, h, a, b, stages, tmp)
            if fine.shape[0] > 1:
                fine_row(fine[row0 + j], (row0 + j) * h, s, cur, pc)
            continue
        t = t0
        while ev < n_ev and times[ev] < t1 - tol:
            if times[ev] - t > tol:
                plant_step(s, cur, pc, times[ev] - t, a, b, stages, tmp)
                t = times[ev]
            if kinds[ev] == 0:
                cur[0] = u_next[0]
                cur[1] = u_next[1]
            else:
                for m in range(capture.shape[0]):
                    capture[m] = s[m]
            ev += 1
        plant_step(s, cur, pc, t1 - t, a, b, stages, tmp)
        if fine.shape[0] > 1:
            fine_row(fine[row0 + j], (row0 + j) * h, s, cur, pc)
    while ev < n_ev:          # at the very end of the period (round-off)
        if kinds[ev] == 1:
            for m in range(capture.shape[0]):
                capture[m] = s[m]
        ev += 1


@jit
def _closed_loop_period(z, ref, k, substeps, pc, pn, cc, h, a, b, c, stages, tmp, dxc, info, u,
                        no_noise, no_counts, fine):
    """``substeps`` RK steps of ``h`` of plant + controller from sample ``k`` (continuous mode)."""
    for j in range(substeps):
        _closed_loop_step(z, ref, 2 * (k * substeps + j), pc, pn, cc, h, a, b, c,
                          stages, tmp, dxc, info, u, no_noise, no_counts)
        if fine.shape[0] > 1:
            row = k * substeps + j + 1
            fine_row(fine[row], row * h, z, u, pc)


# The parts of a sample that never see the controller's constants. The large ones (_apply, with
# the log row; _sampled_period, with the plant's periods) are compiled once for every tracking
# law and called: run_segment, which calls the law, is compiled once per law. The small ones are
# inlined: a call per sample of each cost more than their compile (benchmarks/README.md).
@jit_inline
def _phase_of(z, k, phase, pc, phases):
    """The payload phase at sample ``k`` and its plant constants, after ``phase`` and ``pc``; the
    landing applied to ``z`` at the sample a phase starts."""
    p = next_phase(phase, k, phases.steps)
    if p == phase:
        return phase, pc
    if k == phases.steps[p]:      # the landing itself (not a segment resuming past it)
        land(z, phases.jumps[p])
    return p, phase_consts(phases.consts[p])


@jit_inline
def _measured_state(z, k, mbuf, timing):
    """The state the controller measures at sample ``k``: this sample's, or with a measurement
    delay (``timing[1]`` whole periods, ``timing[2]`` a fraction) the one kept in the ring ``mbuf``."""
    m_delay = int(timing[1])
    m_frac = timing[2]
    if not (m_delay > 0 or m_frac > 0.0):
        return z[:N_STATE]
    n_buf = m_delay + 1
    if m_frac == 0.0:           # the state of m_delay samples ago: keep this sample's
        for m in range(N_MEASURED):
            mbuf[k % n_buf, m] = z[m]
    return mbuf[(k - m_delay) % n_buf] if k - m_delay >= (1 if m_frac > 0.0 else 0) else mbuf[n_buf]


@jit
def _apply(z, k, queue, delay, timing, u_r, u_l, u, u_next, pc, r, info, period, substeps, fine, log):
    """Sample ``k``'s command ``(u_r, u_l)`` through the actuation delay into the held ``u`` (and
    ``u_next``, the one a fractional delay switches to), the drive's hold, the peaks, the log."""
    s = z[:N_STATE]
    u[0], u[1], u_next[0], u_next[1] = delayed_commands(queue, 0, k, delay, timing[0], u_r, u_l)
    z[V], z[OMEGA] = held_velocity(z[V], z[OMEGA], u[0], u[1], pc)
    track_peaks(s, u[0], u[1], pc)
    log_sample(log[k], k, period, r, s, info, u, pc)
    if fine.shape[0] > 1:
        fine_row(fine[k * substeps], k * period, s, u, pc)


@jit
def _sampled_period(z, k, dxc, u, u_next, timing, mbuf, pc, period, h, a, b, stages, tmp, substeps, fine):
    """A sampled controller's period from sample ``k``: its states' Euler step by ``dxc``, the
    plant's ``substeps`` with the command held (and the events of fractional delays)."""
    frac, m_delay, m_frac = timing[0], int(timing[1]), timing[2]
    advance_controller(z, N_STATE, 1, z[N_STATE:], dxc, period)
    s = z[:N_STATE]
    if frac > 0.0 or m_frac > 0.0:
        _plant_period_events(s, u, u_next, frac * period if frac > 0.0 else -1.0,
                             (1.0 - m_frac) * period if m_frac > 0.0 else -1.0, mbuf[(k + 1) % (m_delay + 1)],
                             pc, h, a, b, stages, tmp, substeps, fine, k * substeps + 1)
    else:
        _plant_period(s, u, pc, h, a, b, stages, tmp, substeps, fine, k * substeps + 1)


@jit_inline
def _blew_up(z, k, period, log):
    """Whether the run diverged in the period after sample ``k`` (then logged as such in row k + 1)."""
    if run_diverged(z, z[N_STATE]):
        log_blowup(log[k + 1], k + 1, period, z)
        return True
    return False


@jit
def run_kernel(z, ref, clock, tab, phases, pn, cc, sensing, log):
    """Simulate ``clock.n_steps`` control periods from ``z`` = (plant 8, controller 8).

    ``tab`` is the integrator's :class:`~ddmr.sim.integrators.Tableau`. (With ``"rk4"`` its
    step gives the very bits of :func:`ddmr.model.plant.plant_rk4_step`, which the batch
    engine vectorises.) ``clock`` (:class:`~ddmr.sim.bundles.Clock`) is the timing;
    ``sensing`` (:class:`~ddmr.sim.bundles.Sensing`) the noise, the encoders and the delays.

    ``phases.consts[p]`` are the plant constants from control step ``phases.steps[p]`` on
    (payload events); at the sample a phase starts, ``(v, ω)`` becomes ``phases.jumps[p]``
    (4,, a row-major 2 × 2 matrix) times it (a payload landing from rest; the identity for
    one that lands with the robot, :func:`land`).
    Fills ``log`` (n_steps + 1, n_log) and returns the number of rows written. A
    run that diverged returns ``-rows``: its last row holds only the time and the state
    that left the bounds.
    """
    carry = Carry(z, np.zeros(2), np.zeros((sensing.delay + 2, 2)), measurement_buffer(z, sensing.timing))
    fine = np.zeros((1, len(FINE_LABELS)))          # (no plant-rate log)
    # (k0 typed int64, as from Python: a literal 0 compiled run_segment a second time)
    return run_segment(carry, ref, clock, tab, phases, pn, cc, sensing, fine, log, np.int64(0), clock.n_steps + 1)


@jit
def run_segment(carry, ref, clock, tab, phases, pn, cc, sensing, fine, log, k0, k1):
    """Control samples ``k0 .. k1 - 1`` of :func:`run_kernel` (rows ``k0 ..`` of ``log``), and
    their integrator steps into ``fine`` when it has more than one row (:data:`FINE_LABELS`;
    row ``k · substeps + j`` is the plant at ``t_k + j h``).

    The actuation delay is ``delay + timing[0]`` periods (``0 <= timing[0] < 1``), the
    measurement delay ``timing[1] + timing[2]`` (whole, fraction; ``sensing``): the
    controller at ``t_k`` measures the state of ``t_k − delay``, captured inside the period
    it falls in (:func:`_plant_period_events`) into the ring ``carry.mbuf``. ``carry``
    (:class:`~ddmr.sim.bundles.Carry`: the state, the encoder counts, the command ring, the
    measurement ring) carries the run from one segment to the next. Returns ``k1`` when the
    segment ends before the run does, else what :func:`run_kernel` returns.
    """
    z, counts, queue, mbuf = carry.z, carry.counts, carry.queue, carry.mbuf
    n_steps, substeps, period, continuous, ref_step = (clock.n_steps, clock.substeps, clock.period,
                                                       clock.continuous, clock.ref_step)
    a, b, c = tab.a, tab.b, tab.c
    noise, cpr, delay, timing = sensing.noise, sensing.cpr, sensing.delay, sensing.timing
    h = period / substeps
    n_st = b.shape[0]
    nz = N_STATE + N_CTRL_STATE
    stages = np.empty((n_st, nz))
    tmp = np.empty(nz)
    dxc = np.empty(N_CTRL_STATE)
    info = np.empty(N_INFO)
    u = np.empty(2)
    u_next = np.empty(2)
    no_noise = np.zeros(N_NOISE)
    no_counts = np.zeros(2)
    phase = 0
    pc = phase_consts(phases.consts[0])
    for k in range(k0, min(k1, n_steps + 1)):
        phase, pc = _phase_of(z, k, phase, pc, phases)
        r = ref[ref_step * k]
        u_r, u_l = _sample(_measured_state(z, k, mbuf, timing), k, noise[k], cpr, counts, period, pn, pc,
                           z[N_STATE:], r, cc, dxc, info)
        _apply(z, k, queue, delay, timing, u_r, u_l, u, u_next, pc, r, info, period, substeps, fine, log)
        if k == n_steps:
            return k + 1
        if continuous:
            _closed_loop_period(z, ref, k, substeps, pc, pn, cc, h, a, b, c, stages, tmp, dxc, info, u,
                                no_noise, no_counts, fine)
        else:
            _sampled_period(z, k, dxc, u, u_next, timing, mbuf, pc, period, h, a, b, stages, tmp, substeps, fine)
        if _blew_up(z, k, period, log):
            return -(k + 2)
    return k1 if k1 <= n_steps else n_steps + 1
