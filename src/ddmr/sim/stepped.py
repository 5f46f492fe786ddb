"""The single-run loop for a plant stepped in Python (a backend numba cannot compile, e.g.
:class:`ddmr.model.mujoco_plant.MujocoPlant`).

A stepped plant has ``reset(state)`` (the N_STATE kernel state, :data:`ddmr.model.plant.
KERNEL_STATE`), ``advance(state, u_R, u_L, duration_s)`` (the command held; writes the new
kernel state in place), ``wheel_angles()`` (what encoders count, [rad]),
``set_robot(robot)`` (a payload landed), ``scale_velocities(f_v, f_ω)`` (one landed from
rest) and ``slip_m()`` (its no-slip violation so far, [m]).

The same sample as :func:`ddmr.sim.loop.run_segment` in sampled mode (measurement,
the compiled controller, the delay queue, the log row), with the plant advanced by the
backend's ``advance(state, u_R, u_L, period)`` over each hold interval. Encoders count
the backend's own wheel angles (which differ from the reduced model's when the wheels
slip).
"""

from __future__ import annotations

import math

import numpy as np

from ..control.tracking import N_CTRL_STATE, N_INFO
from ..model.plant import N_MEASURED, N_STATE, OMEGA, V
from .sample import (advance_controller, delayed_commands, landed, log_blowup, log_sample, measured_at, next_phase,
                     run_diverged)


def run_stepped(backend, plants, z, ref, n_steps, period, phase_steps, jumps, pn, cc, noise, cpr, delay,
                log, controller_eval) -> int:
    """Fill ``log`` as :func:`ddmr.sim.loop.run_kernel` does, with its sample's own
    functions (measurement, delay queue, log row), the plant stepped by ``backend``;
    returns the rows written (negative for a run that diverged)."""
    dxc, info, u = np.empty(N_CTRL_STATE), np.empty(N_INFO), np.zeros(2)
    queue = np.zeros((delay + 2, 2))                # (whole periods of delay only: u_next is u)
    count_r = count_l = 0.0
    backend.reset(z[:N_STATE])
    phase = 0
    pc = plants[0].consts()
    for k in range(n_steps + 1):
        p = next_phase(phase, k, phase_steps)
        if p != phase:
            phase = p
            pc = plants[phase].consts()
            backend.set_robot(plants[phase].robot)
            if k == phase_steps[phase]:      # (diagonal: the scenario refuses a side payload here)
                backend.scale_velocities(float(jumps[phase, 0]), float(jumps[phase, 3]))
                z[V], z[OMEGA] = landed(z[V], z[OMEGA], jumps[phase])
        r = ref[k]
        s = z[:N_STATE]
        phi_r, phi_l = backend.wheel_angles()      # the backend's own wheels (they may slip)
        m = measured_at(s, k, noise[k], cpr, phi_r, phi_l, count_r, count_l, period, pn)
        count_r, count_l = m[N_MEASURED], m[N_MEASURED + 1]
        u_r, u_l = controller_eval(np.array(m[:N_MEASURED]), z[N_STATE:], r, cc, pn, dxc, info)
        u[0], u[1], _, _ = delayed_commands(queue, 0, k, delay, 0.0, u_r, u_l)
        log_sample(log[k], k, period, r, s, info, u, pc)
        if k == n_steps:
            return k + 1
        advance_controller(z, N_STATE, 1, z[N_STATE:], dxc, period)
        state = np.array(z[:N_STATE])
        try:
            backend.advance(state, float(u[0]), float(u[1]), period)
        except FloatingPointError:
            state[:] = math.nan
        z[:N_STATE] = state
        if run_diverged(z, z[N_STATE]):
            log_blowup(log[k + 1], k + 1, period, z)
            return -(k + 2)
    return n_steps + 1


def replay_stepped(stepper, plant, t_s, inputs, *, payload=None) -> np.ndarray:
    """:func:`ddmr.sim.engine.replay` on a stepped plant: the state (n, plant.n_state) at
    each input time, from rest at the origin; the payload lands at the first input time at
    or after its time. ``ValueError`` for an interval that is not whole steps of the
    stepper, ``FloatingPointError`` if the state diverges."""
    t = np.asarray(t_s, dtype=float)
    u = np.asarray(inputs, dtype=float)
    state = np.zeros(N_STATE)
    stepper.reset(state)
    out = np.zeros((t.shape[0], N_STATE))
    landed = payload is None
    for k in range(t.shape[0] - 1):
        if not landed and t[k] >= payload.time_s - 1e-12:
            stepper.set_robot(plant.robot.with_payload(payload.mass_kg, payload.offset_m))
            landed = True
        try:
            stepper.advance(state, float(u[k, 0]), float(u[k, 1]), float(t[k + 1] - t[k]))
        except ValueError as exc:
            raise ValueError(f"row {k + 1} (t = {t[k]:g} to {t[k + 1]:g} s): {exc}") from None
        if not np.all(np.isfinite(state)):
            raise FloatingPointError(f"the state diverged by t={t[k + 1]} s")
        out[k + 1] = state
    return out[:, : plant.n_state]
