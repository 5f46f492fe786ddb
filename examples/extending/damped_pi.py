"""A user's own velocity loop for ddmr: a PI with acceleration feed-forward, tuned by damping.

Per channel (``v`` and ``ω``), the desired body acceleration is the command's own
derivative plus a PI on the velocity error, and the wheel torques that give it are found
through the nominal inertia only (no Coriolis or friction model: the integral takes up
whatever that leaves out)::

    a_v = v̇_c + 2 ζ_v ω_v e_v + ω_v² z_v,        ż_v = e_v − Δa_v / (ω_v² T_w)
    a_ω = ω̇_c + 2 ζ_ω ω_ω e_ω + ω_ω² z_ω,        ż_ω = e_ω − Δa_ω / (ω_ω² T_w)

    τ_R + τ_L = R M_v a_v,        τ_R − τ_L = (R M_ω / L) a_ω

``e_v = v_c − v``, ``e_ω = ω_c − ω``. Whatever the nominal inertia leaves out (the
Coriolis coupling, friction, a payload, a mismatch) acts as an acceleration ``d`` on the
channel, and each error obeys ``ë + 2ζωₙ ė + ωₙ² e = −ḋ``: a second-order system of
natural frequency ``ωₙ`` [rad/s] and damping ``ζ``, which is what the scenario sets
(critically damped at ``ζ = 1``), with no steady error for a constant ``d``.

With DC motors (``actuator.kind = "dc"``) the torques become armature voltages through
the nominal motor at steady current, ``u = R_a τ / (η N K_t) + K_b N ω_wheel``. It assumes
that the motors' electrical time constant ``L_a / R_a`` is short against ``1/ωₙ`` (the
inductance is neglected) and that the back-EMF constant is known; it does not read the
currents. With ideal torque drives the torques are the commands.

``Δa`` is the part of ``a`` the actuators could not give (the commands beyond
``±u_max``, taken back through the same model): while a wheel is saturated the integral
unwinds with the time constant ``T_w`` (back-calculation anti-windup), so a sampled loop's
period must not exceed ``T_w``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numba

from ddmr.control import VelocityLoop, param, register
from ddmr.model.plant import ACTUATOR_DC, OMEGA, V

# Compiled, inlined into ddmr's kernels. No cache=True: it is the kernels that are cached,
# by ddmr, once per version of this file (see "Compiled once per version of your file").
jit_inline = numba.njit(inline="always", error_model="numpy")


class DampedPIConsts(NamedTuple):
    """What the compiled law reads (derived from the parameters by ``kernel_values``)."""

    kp_v: float     # 2 ζ_v ω_v [1/s]
    ki_v: float     # ω_v² [1/s²]
    kp_w: float     # 2 ζ_ω ω_ω [1/s]
    ki_w: float     # ω_ω² [1/s²]
    aw_v: float     # 1 / (ω_v² T_w) [s]
    aw_w: float     # 1 / (ω_ω² T_w) [s]


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class DampedPI(VelocityLoop):
    """PI on v and ω with acceleration feed-forward through the nominal inertia."""

    bandwidth_v: float = param(20.0, unit="rad/s", symbol="ω_v", gt=0.0, log=True,
                               description="natural frequency of the v error")
    damping_v: float = param(1.0, unit="-", symbol="ζ_v", gt=0.0, le=10.0,
                             description="damping ratio of the v error")
    bandwidth_w: float = param(30.0, unit="rad/s", symbol="ω_ω", gt=0.0, log=True,
                               description="natural frequency of the omega error")
    damping_w: float = param(1.0, unit="-", symbol="ζ_ω", gt=0.0, le=10.0,
                             description="damping ratio of the omega error")
    windup_time_s: float = param(0.02, unit="s", symbol="T_w", gt=0.0,
                                 description="time constant of the integral's unwinding while a wheel saturates")
    name = "damped_pi"
    title = "DPI"
    summary = "PI with acceleration feed-forward through the nominal inertia, set by bandwidth and damping"
    state = ("z_v", "z_w")
    Consts = DampedPIConsts

    def kernel_values(self, nominal) -> dict[str, float]:
        ki_v = self.bandwidth_v ** 2
        ki_w = self.bandwidth_w ** 2
        return dict(kp_v=2.0 * self.damping_v * self.bandwidth_v, ki_v=ki_v,
                    kp_w=2.0 * self.damping_w * self.bandwidth_w, ki_w=ki_w,
                    aw_v=1.0 / (ki_v * self.windup_time_s), aw_w=1.0 / (ki_w * self.windup_time_s))

    @classmethod
    def retune_hints(cls) -> tuple[str, str]:
        # what a run's warnings tell the user to change (default: every parameter)
        gains = "controller.damped_pi.bandwidth_v, bandwidth_w"
        return gains, f"lower the bandwidths ({gains})"

    def sample_period_limit_s(self, *, named: bool = False):
        # forward Euler on the unwinding integral (rate 1/T_w) is monotone for T <= T_w
        return (self.windup_time_s, "windup_time_s") if named else self.windup_time_s


@jit_inline
def _clip(x, limit):
    return -limit if x < -limit else (limit if x > limit else x)


@jit_inline
def _law(k, s, e_v, e_w, vc_dot, wc_dot, xc, pn, u_max):
    a_v = vc_dot + k.kp_v * e_v + k.ki_v * xc[0]
    a_w = wc_dot + k.kp_w * e_w + k.ki_w * xc[1]
    u1 = pn.R * pn.M_v * a_v                    # τ_R + τ_L [N m]
    u2 = pn.R * pn.M_w * a_w / pn.L             # τ_R − τ_L [N m]
    u_r = 0.5 * (u1 + u2)
    u_l = 0.5 * (u1 - u2)
    per_torque = 1.0                            # command per N m of wheel torque
    if pn.actuator == ACTUATOR_DC:
        w_r = (s[V] + pn.L * s[OMEGA]) / pn.R   # wheel speeds [rad/s]
        w_l = (s[V] - pn.L * s[OMEGA]) / pn.R
        per_torque = pn.R_a / pn.k_tau
        u_r = per_torque * u_r + pn.k_emf * w_r
        u_l = per_torque * u_l + pn.k_emf * w_l
    # what the actuators cannot give, back in channel accelerations (anti-windup)
    d_r = (u_r - _clip(u_r, u_max)) / per_torque
    d_l = (u_l - _clip(u_l, u_max)) / per_torque
    da_v = (d_r + d_l) / (pn.R * pn.M_v)
    da_w = pn.L * (d_r - d_l) / (pn.R * pn.M_w)
    return u_r, u_l, (e_v - k.aw_v * da_v, e_w - k.aw_w * da_w), math.nan, math.nan


@jit_inline
def _init(k, e_v, e_w):
    return 0.0, 0.0


DampedPI.law = _law
DampedPI.init = _init
register(DampedPI)
