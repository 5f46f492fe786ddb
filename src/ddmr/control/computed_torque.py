"""Computed-torque velocity loop: the kinematic commands tracked by inverting the dynamics.

Fierro & Lewis's backstepping with the dynamics: the wheel torques that make the nominal
model's accelerations ``v̇ = f̂_v + b̂_v u₁``, ``ω̇ = f̂_ω + b̂_ω u₂`` equal to the commands'
derivatives plus a proportional (and optionally integral) correction::

    u₁ = b̂_v⁻¹ (v̇_c + λ_v e_v + κ_v ∫e_v − f̂_v),   u₂ = b̂_ω⁻¹ (ω̇_c + λ_ω e_ω + κ_ω ∫e_ω − f̂_ω)

``e_v = v_c − v``, ``u = (τ_R + τ_L, τ_R − τ_L)`` [N m] (the reduced Lagrange dynamics,
``docs/sliding_mode.md``). With a perfect model, ideal torque drives and no integral
action, ``ė_v = −λ_v e_v`` exactly. With a chassis heavier than the model by ``M_v'/M_v =
1/β`` the law gives ``ė_v = −β λ_v e_v + (1 − β) v̇_c + β f̂_v − f_v`` (``f`` the real
drift): where the drifts agree (``ω = 0``, so that ``m_c d ω²`` vanishes) the pole moves to
``−β λ_v`` and a commanded acceleration ``a`` leaves an error ``(1 − β) a / (β λ_v)``
(without integral action). These hold with ``v̇_c`` an outside input; inside the cascade,
where ``v̇_c`` depends on ``v`` through the along-track gain, the two poles of the ``v``
channel solve ``s² + β (k₁ + λ_v) s + β λ_v k₁ = 0``
(``tests/control/test_computed_torque.py``).
With DC motors the torques become armature voltages through the nominal motor (the
inductance neglected), as for the torque-level SMC.

References
----------
R. Fierro, F. L. Lewis, "Control of a nonholonomic mobile robot: backstepping kinematics
into dynamics", J. Robotic Systems 14(3), 1997, pp. 149-163.
"""

from __future__ import annotations

import dataclasses
import math

from .._jit import jit_inline
from ..model.plant import OMEGA, V
from .protocol import VelocityLoop, param, register
from .sliding_mode import torque_commands, torque_level_model


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class ComputedTorqueVelocity(VelocityLoop):
    """Computed torque on both channels: the velocity errors decay at ``λ`` [1/s]."""

    rate_v: float = param(50.0, unit="1/s", symbol="λ_v", gt=0.0, log=True,
                          description="decay rate of the v error with a perfect model")
    rate_w: float = param(50.0, unit="1/s", symbol="λ_ω", gt=0.0, log=True,
                          description="decay rate of the omega error with a perfect model")
    integral_v: float = param(0.0, unit="1/s^2", symbol="κ_v", ge=0.0,
                              description="integral gain on the v error (0: none)")
    integral_w: float = param(0.0, unit="1/s^2", symbol="κ_ω", ge=0.0,
                              description="integral gain on the omega error (0: none)")
    name = "computed_torque"
    title = "CT"
    summary = "computed torque: the nominal dynamics inverted (Fierro & Lewis 1997)"
    state = ("int_e_v", "int_e_w")
    builtin = True


@jit_inline
def _ct_law(k, s, e_v, e_w, vc_dot, wc_dot, xc, pn, u_max):
    f_v, f_w, b_v, b_w = torque_level_model(s[V], s[OMEGA], pn)
    u1 = (vc_dot + k.rate_v * e_v + k.integral_v * xc[0] - f_v) / b_v
    u2 = (wc_dot + k.rate_w * e_w + k.integral_w * xc[1] - f_w) / b_w
    u_r, u_l = torque_commands(u1, u2, s, pn)
    return u_r, u_l, (e_v, e_w), math.nan, math.nan


@jit_inline
def _ct_init(k, e_v, e_w):
    return 0.0, 0.0


ComputedTorqueVelocity.law = _ct_law
ComputedTorqueVelocity.init = _ct_init
register(ComputedTorqueVelocity)
