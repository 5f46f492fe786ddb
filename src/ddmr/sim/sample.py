"""One control sample's compiled parts, the same in every engine: what the controller
measures (noise, encoders), the delay queue of its commands, the controller's Euler step,
an ideal-velocity drive's hold, the log row, the payload phase and its landing, the
divergence test, the plant's RK step and the noise draw.

The single-run loop (:mod:`ddmr.sim.loop`), the batch engine's lanes (:mod:`ddmr.sim.lanes`)
and the loop of a plant stepped in Python (:mod:`ddmr.sim.stepped`) are made of these.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import jit, jit_inline, njit
from .._layout import unflatten
from ..control.backstepping import tracking_errors
from ..control.tracking import INFO_LABELS, N_CTRL_STATE, N_INFO, controller_law
from ..model.kinematics import wheel_speeds
from ..model.motor import saturate
from ..model.plant import (ACTUATOR_DC, ACTUATOR_VELOCITY, ENERGY, I_R, N_MEASURED, N_STATE, ODO, OMEGA,
                           STATE_BOUNDS, STATE_LABELS, THETA, TOTAL_LABELS, V, X, Y, Plant, commanded_velocity,
                           driver_voltages, drive_torques, plant_rhs, track_peaks, wheel_drive_torques)
from ..trajectory.base import REF_LABELS
from .disturbances import N_NOISE, NOISE_FIELDS
from .integrators import rk_combine, rk_update

#: The kernel's log, one row per control sample. ``e_x, e_y, e_theta`` are the tracking
#: errors of the TRUE pose; ``*_measured`` those the controller computed from what it
#: measured (noise, encoders); then the run's totals since t = 0, integrated with the plant
#: (:data:`ddmr.model.plant.TOTAL_LABELS`: the energies, and the squared integrals and peaks of
#: the torques and currents, over every integrator step, which the metrics read).
LOG_LABELS = (("t",) + REF_LABELS[:5] + STATE_LABELS + INFO_LABELS + ("u_R", "u_L", "tau_R", "tau_L")
               + ("e_x", "e_y", "e_theta") + TOTAL_LABELS)

# a noise row is indexed by the state's own indices (noise[V] is v's)
assert all(f.startswith(STATE_LABELS[j] + "_") for j, f in enumerate(NOISE_FIELDS))

#: Column of each logged signal.
COLUMN = {name: j for j, name in enumerate(LOG_LABELS)}

_C_REF, _C_STATE, _C_INFO, _C_U, _C_E, _C_ENERGY = (COLUMN["x_r"], COLUMN["x"], COLUMN[INFO_LABELS[0]], COLUMN["u_R"],
                                                    COLUMN["e_x"], COLUMN["electrical_energy"])


def _divergence_test():
    """``diverged(s)``, generated from the bounds of :data:`ddmr.model.plant.KERNEL_STATE`:
    whether the kernel state ``s`` (array or N_STATE-tuple) is non-finite or beyond them.
    Branch-free (``0 · x`` is 0 for every finite ``x``, NaN otherwise) and on constant
    indices, so that a loop over runs vectorises."""
    finite = " + ".join(f"0.0 * s[{j}]" for j in range(N_STATE))
    bounded = "".join(f" and abs(s[{j}]) <= {b!r}" for j, b in enumerate(STATE_BOUNDS) if math.isfinite(b))
    ns: dict = {}
    exec(f"def diverged(s):\n    return not (({finite}) == 0.0{bounded})\n", ns)
    fn = ns["diverged"]
    fn.__doc__ = _divergence_test.__doc__
    return njit(inline="always", error_model="numpy")(fn)


diverged = _divergence_test()


# Compiled once on its own, not inlined into the loops that step the plant (four places in
# the single-run loop): inlined, the plant's equations were compiled once per place, which
# took half the single-run kernel's cold compile (49 s of 102 s in the period with events).
# A call per integrator step costs nothing measurable next to the step's RK stages.
@jit
def plant_step(s, u, pc, h, a, b, stages, tmp):
    """One explicit RK step of the plant alone, ``u`` held; updates ``s`` in place."""
    n_st = b.shape[0]
    for i in range(n_st):
        rk_combine(s, h, a[i], stages, i, N_STATE, tmp)
        plant_rhs(tmp, u, pc, stages[i])
    rk_update(s, h, b, stages, N_STATE)
    track_peaks(s, u[0], u[1], pc)


@jit
def draw_noise(std, seed, out):
    """Fill ``out`` (n, N_NOISE) with Gaussian noise of standard deviations ``std`` (N_NOISE,)
    from ``seed`` (:data:`ddmr.sim.disturbances.NOISE_FIELDS`).

    numba's generator (Mersenne Twister, per thread) seeded here, so that every engine,
    in any thread, draws the same numbers for the same seed.
    """
    np.random.seed(seed)
    for k in range(out.shape[0]):
        for j in range(N_NOISE):
            out[k, j] = np.random.normal(0.0, 1.0) * std[j]


_PC0 = Plant().consts()     # the type of the plant constants, for reading them from rows


@jit_inline
def phase_consts(row):
    """The :class:`PlantConsts` flattened into ``row`` (generated from its fields)."""
    return unflatten(row, 0, 1, _PC0)


@jit_inline
def measured_at(s, k, noise, cpr, phi_r, phi_l, count_r, count_l, period, pn):
    """What the controller sees at sample ``k`` of the kernel state ``s`` (array or tuple):
    the state plus the noise row ``noise`` (:data:`ddmr.sim.disturbances.NOISE_FIELDS`), with encoder velocities when
    ``cpr > 0``: the counts of the true wheel angles ``phi_r, phi_l`` [rad] against the
    previous sample's ``count_r, count_l``, turned into ``v, ω`` with the geometry the
    controller believes, ``pn``. Returns the N_MEASURED measured values and this sample's
    two counts."""
    m_v = s[V] + noise[V]
    m_w = s[OMEGA] + noise[OMEGA]
    c_r = count_r
    c_l = count_l
    if cpr > 0:
        step = 2.0 * math.pi / cpr
        c_r = math.floor(phi_r / step)
        c_l = math.floor(phi_l / step)
        if k > 0:
            w_r = (c_r - count_r) * step / period
            w_l = (c_l - count_l) * step / period
            m_v = 0.5 * pn.R * (w_r + w_l) + noise[V]
            m_w = 0.5 * pn.R * (w_r - w_l) / pn.L + noise[OMEGA]
    return (s[X] + noise[X], s[Y] + noise[Y], s[THETA] + noise[THETA], m_v, m_w, s[5], s[6], s[7], c_r, c_l)


@jit_inline
def measured(s, k, noise, cpr, count_r, count_l, period, pn, pc):
    """:func:`measured_at` of the reduced model, whose wheels turn by ``(odo ± L θ)/R``, with
    the REAL geometry ``pc`` (so a mismatch shows in what the encoders count)."""
    return measured_at(s, k, noise, cpr, (s[ODO] + pc.L * s[THETA]) / pc.R, (s[ODO] - pc.L * s[THETA]) / pc.R,
                       count_r, count_l, period, pn)


@jit_inline
def delayed_commands(queue, base, k, delay, frac, u_r, u_l):
    """A delay of ``delay + frac`` periods (``0 <= frac < 1``): put sample ``k``'s command
    ``(u_r, u_l)`` into the ring ``queue[base : base + delay + 2]`` (rows of 2) and return
    ``(u_R, u_L, u_R⁺, u_L⁺)``: the command applied from the sample on, and the one applied
    from ``frac`` of the period on; those of ``delay + 1`` and of ``delay`` samples ago (0
    before the first). With ``frac = 0`` both are the one of ``delay`` samples ago; with no
    delay at all, the command itself (the ring untouched)."""
    if delay == 0 and frac == 0.0:
        return u_r, u_l, u_r, u_l
    m = delay + 2
    queue[base + k % m, 0] = u_r
    queue[base + k % m, 1] = u_l
    n_r = n_l = 0.0
    if k >= delay:
        n_r = queue[base + (k - delay) % m, 0]
        n_l = queue[base + (k - delay) % m, 1]
    if frac == 0.0:
        return n_r, n_l, n_r, n_l
    if k >= delay + 1:
        return queue[base + (k - delay - 1) % m, 0], queue[base + (k - delay - 1) % m, 1], n_r, n_l
    return 0.0, 0.0, n_r, n_l


@jit_inline
def next_phase(phase, k, phase_step):
    """The payload phase at control step ``k``, from ``phase``: the last ``p`` whose
    ``phase_step[p]`` is at or before ``k`` (the steps increase; padding past the run's end
    is never reached)."""
    while phase + 1 < phase_step.shape[0] and k >= phase_step[phase + 1]:
        phase += 1
    return phase


@jit_inline
def landed(v, w, jump):
    """``(v, ω)`` after a payload lands: ``J (v, ω)`` for the row-major 2 × 2 ``jump`` (4,)
    (the identity for a landing with the robot; :func:`ddmr.sim.inputs.payload_phases`)."""
    return jump[0] * v + jump[1] * w, jump[2] * v + jump[3] * w


@jit_inline
def held_velocity(v, w, u_r, u_l, pc):
    """``(v, ω)`` of the body under the held command: the commanded wheel speeds' for an
    ideal-velocity drive (the body moves as commanded), ``(v, w)`` as they are otherwise."""
    if pc.actuator == ACTUATOR_VELOCITY:
        return commanded_velocity(u_r, u_l, pc)
    return v, w


@jit_inline
def advance_controller(x, base, stride, xc, d, period):
    """The controller's states one period on by forward Euler, ``xc + T ẋc``, written into
    ``x[base + j · stride]`` (``xc`` and ``d`` arrays or tuples of N_CTRL_STATE)."""
    for j in range(N_CTRL_STATE):
        x[base + j * stride] = xc[j] + period * d[j]


@jit_inline
def run_diverged(s, xc0):
    """Whether a closed-loop run left its bounds: the kernel state ``s`` (:func:`diverged`) or
    the controller's first state ``xc0`` not finite."""
    return diverged(s) or not math.isfinite(xc0)


@jit_inline
def log_sample(row, k, period, r, s, info, u, pc):
    """Write sample ``k`` into its log ``row``: the time, the reference ``r``, the kernel state
    ``s``, the controller's ``info``, the applied inputs ``u`` (saturated) and torques, the
    errors of the true pose and the energies (:data:`COLUMN`)."""
    row[0] = k * period
    for j in range(5):          # (element by element: a slice copy compiles numba's shape-error
        row[_C_REF + j] = r[j]  # messages, a tenth of the cold compile)
    for j in range(7):
        row[_C_STATE + j] = s[j]
    for j in range(N_INFO):
        row[_C_INFO + j] = info[j]
    row[_C_U] = saturate(u[0], pc.u_max)
    row[_C_U + 1] = saturate(u[1], pc.u_max)
    row[_C_U + 2], row[_C_U + 3] = drive_torques(s, u, pc)
    row[_C_E], row[_C_E + 1], row[_C_E + 2] = tracking_errors(s[X], s[Y], s[THETA], r)
    for j in range(N_STATE - ENERGY):
        row[_C_ENERGY + j] = s[ENERGY + j]


@jit_inline
def land(z, jump):
    """A payload lands: ``(v, ω)`` of the kernel state ``z`` (array, in place) become
    ``J (v, ω)`` for the row-major 2 × 2 ``jump`` (4,) (the identity for a landing with the
    robot; :func:`payload_phases`)."""
    z[V], z[OMEGA] = landed(z[V], z[OMEGA], jump)


@jit_inline
def log_blowup(row, k, period, z):
    """The log ``row`` of sample ``k`` of a run that diverged: the time and the state that
    left the bounds (for the report), NaN elsewhere."""
    for j in range(row.shape[0]):
        row[j] = math.nan
    row[0] = k * period
    for j in range(7):
        row[_C_STATE + j] = z[j]


@jit_inline
def sample_step(s, k, noise, cpr, count_r, count_l, period, pn, pc, xc, ref, cc):
    """One control sample, the same in every engine: what the controller measures of the
    kernel state ``s`` (:func:`measured`), then the cascade on it
    (:func:`ddmr.control.tracking.controller_law`). Returns ``(u_R, u_L, ẋc, info, count_R,
    count_L)``: the raw wheel commands, the rates of the controller state ``xc``, its
    :data:`INFO_LABELS` and this sample's encoder counts. Scalars and tuples in and out,
    so that the batch engine's loop over lanes vectorises it."""
    m = measured(s, k, noise, cpr, count_r, count_l, period, pn, pc)
    u_r, u_l, d, info = controller_law((m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7]), xc, ref, cc, pn)
    return u_r, u_l, d, info, m[8], m[9]


@jit
def fine_row(row, t, s, u, pc):
    """One row of the plant-rate log (:data:`FINE_LABELS`) at time ``t`` [s]: the state, the
    wheel torques, the voltages the driver puts on the armatures (the command for torque
    drives) and the electrical power at the terminals."""
    w_r, w_l = wheel_speeds(s[V], s[OMEGA], pc.R, pc.L)
    row[0] = t
    row[1] = s[V]
    row[2] = s[OMEGA]
    row[3] = s[I_R]
    row[4] = s[I_R + 1]
    row[5], row[6] = wheel_drive_torques(s[I_R], s[I_R + 1], u[0], u[1], pc, w_r, w_l)
    if pc.actuator == ACTUATOR_DC:
        row[7], row[8], _, _ = driver_voltages(u[0], u[1], s[I_R], s[I_R + 1], w_r, w_l, pc)
    else:
        row[7] = saturate(u[0], pc.u_max)
        row[8] = saturate(u[1], pc.u_max)
    row[9] = row[7] * s[I_R] + row[8] * s[I_R + 1] if pc.actuator == ACTUATOR_DC else 0.0


@jit_inline
def measurement_buffer(z, timing):
    """The ring of delayed measurements (``timing[1] + 1`` rows, N_MEASURED) and after it a
    row that keeps the initial state (what a sensor that lags returns before the run's start)."""
    mbuf = np.empty((int(timing[1]) + 2, N_MEASURED))
    for j in range(mbuf.shape[0]):
        for m in range(N_MEASURED):
            mbuf[j, m] = z[m]
    return mbuf
