"""``actuator.kind = "velocity_lag"``: wheels that follow their commanded speeds with a
first-order lag, an acceleration limit and a transport delay.

What a robot driven through ROS's ``cmd_vel`` looks like from the outside: its motor
drivers hold wheel speeds with their own loops, so that each wheel's speed ``ω_j``
[rad/s] answers the command ``u_j`` [rad/s], given ``transport_delay_s`` [s] earlier, as::

    dω_j/dt = clip((u_j − ω_j) / τ, −a_max, a_max)        (τ = tau_s, a_max = max_wheel_accel_rad_s2)

so that the body moves at ``v = R (ω_R + ω_L)/2``, ``ω = R (ω_R − ω_L)/(2L)``. A step of
the command is followed by a ramp at ``a_max`` while the error exceeds ``a_max τ``, then
an exponential of time constant ``τ``. It is also the model that identifying a robot at the
level of its velocity commands gives. The body's mass and the motors are hidden in ``τ`` and
``a_max``: a payload changes nothing, there are no currents, torques or energies (all 0).
Driven by ``velocity_loop = "none"``, which commands the wheel speeds of the tracking law's
``(v_c, ω_c)``.
"""

from __future__ import annotations

import dataclasses
import math

from .._jit import jit_inline
from .actuator import Actuator, register_actuator
from .kinematics import body_velocities, pose_rates, wheel_speeds
from .._params import check_params, param
from .state import N_STATE, OMEGA, THETA, V, state_function

#: its branch of the compiled rates (:func:`ddmr.model.plant.plant_rates`)
ACTUATOR_VELOCITY_LAG = 3


@register_actuator
@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class VelocityLag(Actuator):
    """Velocity-controlled wheels with a first-order lag ``tau_s`` [s], at most
    ``max_wheel_accel_rad_s2`` [rad/s²] (None, or inf, which is stored as None: no limit),
    answering commands ``transport_delay_s`` [s] late; inputs ``(ω_R, ω_L)`` [rad/s].

    >>> VelocityLag(tau_s=0.1).transport_delay_s
    0.0
    """

    tau_s: float = param(0.1, unit="s", gt=0, description="time constant of the wheels' first-order lag")
    max_wheel_accel_rad_s2: float | None = param(None, unit="rad/s^2", gt=0, description=(
        "the wheels' acceleration limit; unset: none"))
    transport_delay_s: float = param(0.0, unit="s", ge=0, description=(
        "time from a wheel-speed command to the wheels' answer; adds to disturbances.delay_s"))
    name = "velocity_lag"
    summary = ("velocity-controlled wheels with a first-order lag tau_s, an acceleration limit and a "
               "transport delay, as a robot driven through ROS's cmd_vel (with velocity_loop = \"none\" only)")
    kind = ACTUATOR_VELOCITY_LAG
    n_state = 5
    inputs = ("w_R", "w_L")
    input_unit = "rad/s"
    input_axis = ("wheel speed command [rad/s]", "speed commands")
    takes_wheel_speeds = True
    landing_jumps = False           # the wheels hold their speeds: a landing changes nothing

    def __post_init__(self) -> None:
        if self.max_wheel_accel_rad_s2 == math.inf:             # no limit, as None
            object.__setattr__(self, "max_wheel_accel_rad_s2", None)
        check_params(self)

    @property
    def input_limit(self) -> float:
        return math.inf


_lag_tuple = state_function("_lag_tuple", "xk, yk, thk, vk, wk, odo",
                            "xk, yk, thk, vk, wk, 0.0, 0.0, odo" + ", 0.0" * (N_STATE - 8))


@jit_inline
def lag_rates(s, u_r, u_l, c):
    """``ds/dt`` (an N_STATE-tuple) of the kernel state ``s`` for the wheel speed commands
    ``(u_r, u_l)`` [rad/s] (already delayed by the engine): each wheel's acceleration
    ``clip((u − ω)/τ, ±a_max)``, the body's from them; the pose and the odometer move with
    ``v, ω``. ``c.tau_s`` is ``τ``, ``c.a_max`` the acceleration limit."""
    w_r, w_l = wheel_speeds(s[V], s[OMEGA], c.R, c.L)
    inv_tau = 1.0 / c.tau_s
    a_r = min(max((u_r - w_r) * inv_tau, -c.a_max), c.a_max)
    a_l = min(max((u_l - w_l) * inv_tau, -c.a_max), c.a_max)
    v_dot, omega_dot = body_velocities(a_r, a_l, c.R, c.L)
    x_dot, y_dot, theta_dot = pose_rates(s[THETA], s[V], s[OMEGA])
    return _lag_tuple(x_dot, y_dot, theta_dot, v_dot, omega_dot, s[V])
