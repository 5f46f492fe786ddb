"""The stepping of a :class:`ddmr.model.mujoco_plant.MujocoPlant`: its state in ddmr's kernel
layout, :meth:`~MujocoStepping.advance` (the DC motors integrated exactly over each MuJoCo
step) and the measurements (wheel angles, slip, kinetic energy). The model itself, and how
it is built, are :mod:`ddmr.model.mujoco_plant`'s.

``mujoco`` is never imported here: the methods use the module the plant was built with.
"""

from __future__ import annotations

import math

import numpy as np

from .plant import (COPPER, ENERGY, FRICTION, GEAR, I_L, I_R, I_SQ, N_STATE, ODO, OMEGA, TAU_PEAK, TAU_SQ, THETA, V, X,
                    Y)


def is_finite_number(value) -> bool:
    """A finite int or float (not a bool)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


class MujocoStepping:
    """The state, the stepping and the measurements of :class:`~ddmr.model.mujoco_plant.MujocoPlant`
    (its base class; ``MujocoPlant.__init__`` builds the MuJoCo model and data these methods use)."""

    # -- the state ----------------------------------------------------------------------

    @staticmethod
    def _yaw(q) -> float:
        """The heading [rad, in (−π, π]] of a free joint's quaternion ``q[3:7]``."""
        qw, qx, qy, qz = q[3], q[4], q[5], q[6]
        return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))

    def _motion(self):
        """``(x, y, yaw, v_x, v_y, ω)`` of C now: position [m], heading [rad] (unwrapped with
        ``support="level"``, else in (−π, π]), world velocity [m/s], yaw rate [rad/s]."""
        q, u = self._data.qpos, self._data.qvel
        if self._level:
            return q[0], q[1], q[3], u[0], u[1], u[3]
        qw, qx, qy, qz = q[3], q[4], q[5], q[6]
        # the world z component of the body-frame angular velocity
        w = (2.0 * (qx * qz - qw * qy) * u[3] + 2.0 * (qy * qz + qw * qx) * u[4]
             + (1.0 - 2.0 * (qx * qx + qy * qy)) * u[5])
        return q[0], q[1], self._yaw(q), u[0], u[1], w

    def reset(self, state) -> None:
        """Put the robot in the kernel ``state`` (10 entries): C at ``(x, y)`` heading ``θ``,
        moving at ``v`` and ``ω``, the wheels at the angles ``(odo ± L θ)/R`` spinning at
        the no-slip speeds ``(v ± L ω)/R``, the currents ``i_R, i_L``; the odometer and the
        energies carry on from ``state``, :meth:`slip_m` restarts at 0. The chassis sits on
        its contacts at the height (and tilt) found at rest."""
        s = np.asarray(state, dtype=float)
        if s.shape != (N_STATE,) or not np.all(np.isfinite(s)):
            raise ValueError(f"`state` must be {N_STATE} finite numbers, got {state!r}.")
        mj, m, d = self._mj, self._model, self._data
        R, L = self._c.R, self._c.L
        theta, v, w = float(s[THETA]), float(s[V]), float(s[OMEGA])
        z = R if self._rest is None else self._rest[0]
        mj.mj_resetData(m, d)
        if self._level:
            d.qpos[0:4] = (s[X], s[Y], z, theta)
            d.qvel[0:4] = (v * math.cos(theta), v * math.sin(theta), 0.0, w)
        else:
            d.qpos[0:3] = (s[X], s[Y], z)
            d.qpos[3:7] = (math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2))
            if self._rest is not None:
                mj.mju_mulQuat(d.qpos[3:7], d.qpos[3:7].copy(), self._rest[1])
            d.qvel[0:6] = (v * math.cos(theta), v * math.sin(theta), 0.0, 0.0, 0.0, w)
        if self._level:
            d.qpos[2] -= R                           # the slide's displacement from the built height
        d.qpos[self._qpos_r], d.qpos[self._qpos_l] = (s[ODO] + L * theta) / R, (s[ODO] - L * theta) / R
        d.qvel[self._dof_r], d.qvel[self._dof_l] = (v + L * w) / R, (v - L * w) / R
        dc = self._plant.is_dc
        self._i = (float(s[I_R]), float(s[I_L])) if dc else (0.0, 0.0)
        self._theta = theta
        self._odo = float(s[ODO])
        self._totals = [float(x) for x in s[ENERGY:N_STATE]]     # energies, squared integrals, peaks
        self._slip = self._lateral = 0.0
        mj.mj_forward(m, d)
        self._bad = self._badqacc()

    def _badqacc(self) -> int:
        return int(self._data.warning[self._mj.mjtWarning.mjWARN_BADQACC].number)

    def _n_steps(self, duration_s: float) -> int:
        h = self._settings.timestep_s
        if not (is_finite_number(duration_s) and duration_s >= 0):
            raise ValueError(f"`duration_s` must be finite and >= 0 [s], got {duration_s!r}.")
        n = round(duration_s / h)
        if abs(n * h - duration_s) > 1e-9 * duration_s:
            raise ValueError(f"`duration_s` = {duration_s!r} s is not a whole number of MuJoCo steps "
                             f"(MujocoSettings.timestep_s = {h!r} s).")
        return n

    def advance(self, state, u_r: float, u_l: float, duration_s: float) -> None:
        """Advance the physics by ``duration_s`` [s] (a whole number of MuJoCo steps; 0 just
        reads the state) with the command ``(u_r, u_l)`` held: armature voltages [V]
        (saturated at ``±U_max``) with DC motors, wheel torques [N m] (clipped at
        ``±torque_limit_nm``) with ideal torque.

        Writes the kernel state into ``state`` (float64, N_STATE entries, in place): ``x, y``
        of C [m]; ``θ`` [rad], continuous over turns; ``v``, C's speed along the heading
        [m/s]; ``ω``, the yaw rate [rad/s]; ``i_R, i_L`` [A]; ``odo = ∫ v dt`` [m]; the energy
        drawn, ``∫ Σ u_j i_j dt``, and the copper loss, ``∫ Σ R_a i_j² dt`` [J]. Raises
        ``FloatingPointError`` if MuJoCo's integration blew up.
        """
        n = self._n_steps(duration_s)
        mj, m, d, c = self._mj, self._model, self._data, self._c
        h = self._settings.timestep_s
        qvel, qfrc = d.qvel, d.qfrc_applied
        dr, dl, R, L = self._dof_r, self._dof_l, c.R, c.L
        lim = c.u_max
        ua_r, ua_l = min(max(float(u_r), -lim), lim), min(max(float(u_l), -lim), lim)
        dc = self._plant.is_dc
        if dc:
            inv_ra, decay, mean, mean2 = 1.0 / c.R_a, self._decay, self._mean, self._mean2
            k_tau, k_emf, b, R_a, eta = c.k_tau, c.k_emf, c.b, c.R_a, c.eta
            inv_eta2 = 1.0 / (eta * eta)
        else:
            qfrc[dr], qfrc[dl] = ua_r, ua_l
        i_r, i_l = self._i
        theta, odo = self._theta, self._odo
        tot = list(self._totals)
        energy, copper = tot[ENERGY - ENERGY], tot[COPPER - ENERGY]
        gear, friction = tot[GEAR - ENERGY], tot[FRICTION - ENERGY]
        tsq_r, tsq_l, isq_r, isq_l = tot[TAU_SQ - ENERGY], tot[TAU_SQ + 1 - ENERGY], tot[I_SQ - ENERGY], tot[I_SQ + 1 - ENERGY]
        peaks = tot[TAU_PEAK - ENERGY:TAU_PEAK - ENERGY + 4]
        slip, lateral = self._slip, self._lateral
        motion = self._motion
        for _ in range(n):
            if dc:
                w_r, w_l = qvel[dr], qvel[dl]
                inf_r, inf_l = (ua_r - k_emf * w_r) * inv_ra, (ua_l - k_emf * w_l) * inv_ra
                del_r, del_l = i_r - inf_r, i_l - inf_l
                mean_r, mean_l = inf_r + del_r * mean, inf_l + del_l * mean
                # the gearbox by the direction of the power flow (ddmr.model.plant.gear_torque)
                tau_r = k_tau * mean_r * (1.0 if mean_r * w_r >= 0.0 else inv_eta2)
                tau_l = k_tau * mean_l * (1.0 if mean_l * w_l >= 0.0 else inv_eta2)
                qfrc[dr], qfrc[dl] = tau_r - b * w_r, tau_l - b * w_l
                energy += h * (ua_r * mean_r + ua_l * mean_l)
                sq_r = inf_r * inf_r + 2.0 * inf_r * del_r * mean + del_r * del_r * mean2    # ∫ i² dt / h
                sq_l = inf_l * inf_l + 2.0 * inf_l * del_l * mean + del_l * del_l * mean2
                copper += h * R_a * (sq_r + sq_l)
                isq_r += h * sq_r
                isq_l += h * sq_l
                tsq_r += h * tau_r * tau_r
                tsq_l += h * tau_l * tau_l
                gear += h * ((k_tau / eta) * (mean_r * w_r + mean_l * w_l) - tau_r * w_r - tau_l * w_l)
                friction += h * b * (w_r * w_r + w_l * w_l)
                i_r, i_l = inf_r + del_r * decay, inf_l + del_l * decay
                peaks[0], peaks[1] = max(peaks[0], abs(tau_r)), max(peaks[1], abs(tau_l))
                peaks[2], peaks[3] = max(peaks[2], abs(i_r)), max(peaks[3], abs(i_l))
            else:
                peaks[0], peaks[1] = max(peaks[0], abs(ua_r)), max(peaks[1], abs(ua_l))
                tsq_r += h * ua_r * ua_r
                tsq_l += h * ua_l * ua_l
            mj.mj_step(m, d)
            _, _, yaw, vx, vy, w = motion()
            theta += math.remainder(yaw - theta, math.tau)
            cs, sn = math.cos(theta), math.sin(theta)
            v = vx * cs + vy * sn
            odo += h * v
            slip += 0.5 * h * (abs(R * qvel[dr] - v - L * w) + abs(R * qvel[dl] - v + L * w))
            lateral += h * abs(vy * cs - vx * sn)
        if self._badqacc() != self._bad:
            raise FloatingPointError("MuJoCo's integration diverged (mjWARN_BADQACC); its data was reset.")
        x, y, _, vx, vy, w = motion()
        self._i = (i_r, i_l)
        tot[ENERGY - ENERGY], tot[COPPER - ENERGY], tot[GEAR - ENERGY], tot[FRICTION - ENERGY] = energy, copper, gear, friction
        tot[TAU_SQ - ENERGY], tot[TAU_SQ + 1 - ENERGY], tot[I_SQ - ENERGY], tot[I_SQ + 1 - ENERGY] = tsq_r, tsq_l, isq_r, isq_l
        tot[TAU_PEAK - ENERGY:TAU_PEAK - ENERGY + 4] = peaks
        self._theta, self._odo, self._totals = theta, odo, tot
        self._slip, self._lateral = slip, lateral
        state[X], state[Y], state[THETA] = x, y, theta
        state[V], state[OMEGA] = vx * math.cos(theta) + vy * math.sin(theta), w
        state[I_R], state[I_L], state[ODO] = i_r, i_l, odo
        state[ENERGY:N_STATE] = tot
        if not np.all(np.isfinite(state[:N_STATE])):
            raise FloatingPointError(f"the MuJoCo state is not finite: {list(state[:N_STATE])}")

    def scale_velocities(self, f_v: float, f_w: float) -> None:
        """Multiply the robot's planar motion: C's velocity by ``f_v``, the yaw rate by
        ``f_w`` (for a payload landing from rest, ``f_v = M_v / M_v'``, ``f_w = M_ω / M_ω'``).
        The wheels' spin changes with it, by ``((f_v − 1) v ± (f_w − 1) L ω)/R``, so that
        rolling wheels keep rolling (and a slipping one keeps its slip speed)."""
        if not (is_finite_number(f_v) and is_finite_number(f_w)):
            raise ValueError(f"`f_v` and `f_w` must be finite numbers, got {f_v!r} and {f_w!r}.")
        d, c = self._data, self._c
        _, _, _, vx, vy, w = self._motion()
        v = vx * math.cos(self._theta) + vy * math.sin(self._theta)
        d.qvel[0:2] *= f_v
        if self._level:
            d.qvel[3] *= f_w
        else:   # add (f_w − 1) ω about the world's z axis, written in the body frame
            qw, qx, qy, qz = d.qpos[3:7]
            d.qvel[3:6] += (f_w - 1.0) * w * np.array([2.0 * (qx * qz - qw * qy), 2.0 * (qy * qz + qw * qx),
                                                       1.0 - 2.0 * (qx * qx + qy * qy)])
        d.qvel[self._dof_r] += ((f_v - 1.0) * v + (f_w - 1.0) * c.L * w) / c.R
        d.qvel[self._dof_l] += ((f_v - 1.0) * v - (f_w - 1.0) * c.L * w) / c.R

    # -- measurements -------------------------------------------------------------------

    def wheel_angles(self) -> tuple[float, float]:
        """The hinge angles ``(φ_R, φ_L)`` [rad], what encoders measure. Rolling without slip
        they stay ``(odo ± L θ)/R``; a slipping wheel turns more or less than that."""
        q = self._data.qpos
        return float(q[self._qpos_r]), float(q[self._qpos_l])

    def slip_m(self) -> float:
        """The wheels' longitudinal slip since :meth:`reset` [m]: ``∫ ½ (|R φ̇_R − (v + L ω)|
        + |R φ̇_L − (v − L ω)|) dt``, the mean distance the two rims slid along their
        rolling direction (0 in the reduced model; it bounds ``∫ |R (φ̇_R + φ̇_L)/2 − v| dt``)."""
        return self._slip

    def lateral_slip_m(self) -> float:
        """C's sideways slip since :meth:`reset` [m]: ``∫ |v_⊥| dt`` (0 in the reduced model)."""
        return self._lateral

    def kinetic_energy_j(self) -> float:
        """MuJoCo's kinetic energy of the whole multibody now, ``½ q̇ᵀ M(q) q̇`` [J] (rotor
        inertia included, as armature); the reduced model's is ``½ M_v v² + ½ M_ω ω²``."""
        mj, m, d = self._mj, self._model, self._data
        mj.mj_forward(m, d)
        res = np.empty(m.nv)
        mj.mj_mulM(m, d, res, d.qvel)
        return 0.5 * float(d.qvel @ res)
