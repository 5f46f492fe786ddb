"""The plant: body dynamics, kinematics and one of the actuator models.

State (named by :data:`STATE_LABELS`)::

    s = (x_m, y_m, theta_rad, v_m_s, omega_rad_s, i_R_a, i_L_a)

Inside the kernels three more entries ride along: the odometer ``∫ v dt`` [m], which
with ``θ`` gives the wheel angles ``φ_R,L = (odo ± L θ)/R`` that encoders measure, and two
energies integrated with the motion, over each hold interval of the input: the electrical
energy drawn from the supply ``∫ Σ_j u_j i_j dt`` [J] (``u_j`` the saturated voltage;
net: energy fed back counts negative) and the copper loss ``∫ Σ_j R_a i_j² dt`` [J]. (For
ideal-torque drives both stay 0.)

With :class:`DCMotors` the input is the pair of armature voltages ``(u_R, u_L)`` [V],
saturated at ``±U_max``. With :class:`IdealTorque` (a current-controlled drive) the input
is the pair of wheel torques ``(τ_R, τ_L)`` [N m], limited to ``±τ_max``; the currents
are then not states (they stay 0 and are dropped from outputs). With :class:`IdealVelocity`
the input is the pair of wheel speeds ``(ω_R, ω_L)`` [rad/s], followed at once: the
kinematic unicycle, for ideal velocity tracking (``velocity_loop = "none"``). With
:class:`ddmr.model.velocity_lag.VelocityLag` the wheel speeds follow the command with a
lag, an acceleration limit and a transport delay.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from .._jit import jit_inline
from .actuator import (ACTUATOR_DC, ACTUATOR_TORQUE, ACTUATOR_VELOCITY, ACTUATORS, Actuator, DCMotors,  # noqa: F401
                       IdealTorque, IdealVelocity)
from .dynamics import body_accelerations, generalized_inertias
from .kinematics import pose_rates, wheel_speeds
from .motor import current_rate, saturate
from .params import MotorParams, RobotParams
from .state import (BRAKE, COPPER, ENERGY, FRICTION, GEAR, I_L, I_PEAK, I_R, I_SQ, KERNEL_STATE,  # noqa: F401
                    N_MEASURED, N_STATE, ODO, OMEGA, STATE_BOUNDS, STATE_LABELS, STATE_UNITS, SUPPLY_LOSS, TAU_PEAK,
                    TAU_SQ, THETA, TOTAL_LABELS, V, X, Y, StateVar, state_function)
from ..sim.integrators import INTEGRATORS, tuple_step
from .velocity_lag import ACTUATOR_VELOCITY_LAG, VelocityLag, lag_rates

class PlantConsts(NamedTuple):
    """Flat constants of the plant for the compiled kernels (built by :meth:`Plant.consts`;
    ``u_max`` is inf for ideal velocity)."""

    actuator: int   # ACTUATOR_DC, ACTUATOR_TORQUE, ACTUATOR_VELOCITY or ACTUATOR_VELOCITY_LAG
    m_c_d: float    # m_c d [kg m]
    M_v: float      # m + 2 I_w / R^2 [kg]
    M_w: float      # I + 2 L^2 I_w / R^2 [kg m^2]
    R: float        # wheel radius [m]
    L: float        # half track [m]
    R_a: float      # armature resistance [ohm]
    L_a: float      # armature inductance [H]
    k_tau: float    # eta N K_t [N m/A]: wheel torque per ampere while the motor drives
    k_emf: float    # K_b N [V s/rad]
    b: float        # viscous wheel friction [N m s/rad]
    u_max: float    # supply voltage [V] (DC) or torque limit [N m] (torque)
    eta: float      # gear efficiency (the wheel drives the motor: torque k_tau i / eta^2 = N K_t i / eta)
    i_max: float    # the driver's current limit [A] (inf: none)
    R_s: float      # the supply's internal resistance [ohm]
    regen: float    # 1: the driver feeds energy back to the supply; 0: it dissipates it
    m_c_dy: float   # m_c d_y [kg m]: the chassis' centre of mass to the left of the x axis
    tau_s: float    # the wheels' lag [s] (VelocityLag; 1 otherwise)
    a_max: float    # the wheels' acceleration limit [rad/s^2] (VelocityLag; inf otherwise)


def input_axis(kinds) -> tuple[str, str]:
    """The ``input_axis`` of the actuator kinds ``kinds`` together (joined by "or" where they differ)."""
    found = [ACTUATORS[k].input_axis for k in dict.fromkeys(kinds)] or [DCMotors.input_axis]
    return " or ".join(a for a, _ in found), " or ".join(b for _, b in found)


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class Plant:
    """A robot body with its actuators.

    Examples
    --------
    >>> p = Plant()
    >>> p.state_labels
    ('x', 'y', 'theta', 'v', 'omega', 'i_R', 'i_L')
    >>> Plant(actuator=IdealTorque()).state_labels
    ('x', 'y', 'theta', 'v', 'omega')
    """

    robot: RobotParams = RobotParams()
    actuator: DCMotors | IdealTorque | IdealVelocity | VelocityLag = DCMotors()

    def __post_init__(self) -> None:
        if not isinstance(self.robot, RobotParams):
            raise TypeError(f"`robot` must be a RobotParams, got {type(self.robot).__name__}.")
        if not isinstance(self.actuator, Actuator):
            names = ", ".join(c.__name__ for c in ACTUATORS.values())
            raise TypeError(f"`actuator` must be one of {names}, got {type(self.actuator).__name__}.")

    @property
    def is_dc(self) -> bool:
        return isinstance(self.actuator, DCMotors)

    @property
    def is_velocity(self) -> bool:
        """Whether the wheels are ideal velocity sources (:class:`IdealVelocity`)."""
        return isinstance(self.actuator, IdealVelocity)

    @property
    def takes_wheel_speeds(self) -> bool:
        """Whether the inputs are wheel speeds [rad/s] (:class:`IdealVelocity`, :class:`VelocityLag`)."""
        return self.actuator.takes_wheel_speeds

    @property
    def n_state(self) -> int:
        """Number of physical states: 7 with DC motors, 5 with ideal torque or velocity."""
        return self.actuator.n_state

    @property
    def state_labels(self) -> tuple[str, ...]:
        return STATE_LABELS[: self.n_state]

    @property
    def input_labels(self) -> tuple[str, str]:
        return self.actuator.inputs

    @property
    def input_limit(self) -> float:
        """``U_max`` [V] with DC motors, ``τ_max`` [N m] with ideal torque, inf with ideal velocity."""
        return self.actuator.input_limit

    @property
    def motor(self) -> MotorParams | None:
        return self.actuator.motor if self.is_dc else None

    def with_payload(self, mass_kg: float, offset_m: float = 0.0, lateral_offset_m: float = 0.0,
                     inertia_kgm2: float = 0.0) -> Plant:
        """This plant with a payload on the chassis (:meth:`RobotParams.with_payload`)."""
        return dataclasses.replace(self, robot=self.robot.with_payload(mass_kg, offset_m, lateral_offset_m,
                                                                       inertia_kgm2))

    def consts(self) -> PlantConsts:
        """The flat constants the compiled kernels use."""
        r = self.robot
        M_v, M_w = generalized_inertias(r, self.motor)
        m_c_dy = r.chassis_mass_kg * r.com_lateral_offset_m
        if self.is_dc:
            m, sup = self.actuator.motor, self.actuator.supply
            return PlantConsts(ACTUATOR_DC, r.chassis_mass_kg * r.com_offset_m, M_v, M_w,
                               r.wheel_radius_m, r.half_track_m, m.armature_resistance_ohm,
                               m.armature_inductance_h,
                               m.gear_efficiency * m.gear_ratio * m.torque_constant_nm_a,
                               m.back_emf_constant_v_s_rad * m.gear_ratio,
                               m.viscous_friction_nm_s_rad, m.supply_voltage_v, m.gear_efficiency,
                               math.inf if m.current_limit_a is None else m.current_limit_a,
                               sup.internal_resistance_ohm, 1.0 if sup.regeneration else 0.0, m_c_dy, 1.0, math.inf)
        lag = self.actuator if isinstance(self.actuator, VelocityLag) else None
        return PlantConsts(self.actuator.kind, r.chassis_mass_kg * r.com_offset_m, M_v, M_w,
                           r.wheel_radius_m, r.half_track_m, 1.0, 1.0, 0.0, 0.0, 0.0,
                           self.actuator.input_limit, 1.0, math.inf, 0.0, 1.0, m_c_dy,
                           1.0 if lag is None else lag.tau_s,
                           math.inf if lag is None or lag.max_wheel_accel_rad_s2 is None
                           else float(lag.max_wheel_accel_rad_s2))


@jit_inline
def gear_torque(i, w, c):
    """Wheel torque [N m] of armature current ``i`` [A] at wheel speed ``w`` [rad/s], by the
    direction of the power flow through the gearbox: ``η N K_t i`` while the motor drives the
    wheel (``i w >= 0``: the motor's power, times η, reaches the wheel), ``N K_t i / η`` while
    the wheel drives the motor (``i w < 0``: the wheel's power, times η, reaches the motor).
    Either way the gearbox loses ``(N K_t i − τ) w >= 0``."""
    t = c.k_tau * i
    return t if i * w >= 0.0 else t * (1.0 / (c.eta * c.eta))


@jit_inline
def wheel_drive_torques(i_r, i_l, u_r, u_l, c, w_r=0.0, w_l=0.0):
    """Torques ``(τ_R, τ_L)`` [N m] the actuators put on the wheels (before friction), from
    the currents [A] and the wheel speeds [rad/s] (DC motors, :func:`gear_torque`) or the raw
    commands [N m] (ideal torque); 0 for velocity-controlled wheels (ideal or lagging: their
    torques are inside the drives, not modelled)."""
    if c.actuator == ACTUATOR_DC:
        return gear_torque(i_r, w_r, c), gear_torque(i_l, w_l, c)
    if c.actuator == ACTUATOR_VELOCITY or c.actuator == ACTUATOR_VELOCITY_LAG:
        return 0.0, 0.0
    return saturate(u_r, c.u_max), saturate(u_l, c.u_max)


@jit_inline
def commanded_velocity(u_r, u_l, c):
    """``(v, ω)`` [m/s, rad/s] of wheels turning at ``(u_r, u_l)`` [rad/s] (ideal velocity)."""
    return 0.5 * c.R * (u_r + u_l), 0.5 * c.R * (u_r - u_l) / c.L


@jit_inline
def drive_torques(s, u, c):
    """:func:`wheel_drive_torques` of a kernel state ``s`` and command ``u`` (2,)."""
    w_r, w_l = wheel_speeds(s[V], s[OMEGA], c.R, c.L)
    return wheel_drive_torques(s[I_R], s[I_L], u[0], u[1], c, w_r, w_l)


@jit_inline
def _window(u, e, c):
    """The voltage [V] the driver applies for the command ``u`` (already within ``±U_max``) at
    back-EMF ``e``: within ``e ± R_a i_max``, where its current loop holds the current at the
    limit (at ``i = ±i_max`` the current's rate is then 0: it never passes the limit), then
    within the supply's ``±U_max`` again (the supply wins)."""
    lim = c.R_a * c.i_max
    return saturate(min(max(u, e - lim), e + lim), c.u_max)


@jit_inline
def driver_voltages(u_r, u_l, i_r, i_l, w_r, w_l, c):
    """What the motor driver puts on the armatures for the raw command ``(u_r, u_l)`` [V].

    The command, saturated at ``±U_max`` and windowed by the current limit (:func:`_window`),
    is a duty ``d_j = u_j / U_max`` of the H-bridges; their supply current is
    ``I_s = d_R i_R + d_L i_L`` (``max(I_s, 0)`` without regeneration), the bus sags to
    ``U_s = max(U_max − R_s I_s, 0)`` and the armatures get ``d_j U_s``. Returns the two
    armature voltages [V], ``I_s`` [A] and the power [W] a driver without regeneration
    dissipates (what the motors feed back). With ``R_s = 0`` and no current limit: the
    saturated command itself, to the bit.
    """
    ua_r = _window(saturate(u_r, c.u_max), c.k_emf * w_r, c)
    ua_l = _window(saturate(u_l, c.u_max), c.k_emf * w_l, c)
    back = ua_r * i_r + ua_l * i_l              # U_max I_s before the bus sags
    i_s = back * (1.0 / c.u_max)
    i_s = i_s if (c.regen > 0.0 or i_s > 0.0) else 0.0
    bus = max(c.u_max - c.R_s * i_s, 0.0)
    scale = bus * (1.0 / c.u_max)
    dumped = 0.0 if (c.regen > 0.0 or back >= 0.0) else -back
    return ua_r * scale, ua_l * scale, i_s, dumped


@jit_inline
def plant_rates(s, u_r, u_l, c):
    """``ds/dt`` of the kernel state ``s`` (an N_STATE-tuple) for the raw command
    ``(u_r, u_l)``, held; the driver (saturation at ``±c.u_max``, current limit, supply sag,
    :func:`driver_voltages`) is applied here. Returns an N_STATE-tuple: the rates of the
    state, of the odometer (``v``) and of the run's totals (:data:`KERNEL_STATE`): the
    electrical power at the motor terminals ``Σ u_j i_j``, the copper, gearbox, friction and
    supply losses and the power a driver without regeneration dissipates [W], ``τ_j²`` and
    ``i_j²``; 0 for the peaks (:func:`track_peaks` takes them after each step).

    With ideal velocity (:class:`IdealVelocity`) the pose moves at the commanded wheel
    speeds and ``v, ω`` do not change (the engines set them to the command at each sample);
    with :class:`ddmr.model.velocity_lag.VelocityLag` the wheels follow the command with a lag
    (:func:`ddmr.model.velocity_lag.lag_rates`).

    Plain arithmetic on scalars (:func:`ddmr._vecmath.sincos` for the heading), so that
    the batch engine's loop over runs compiles to SIMD code.
    """
    if c.actuator == ACTUATOR_VELOCITY:
        vk, wk = commanded_velocity(u_r, u_l, c)
        xk, yk, thk = pose_rates(s[THETA], vk, wk)
        return _velocity_rates(xk, yk, thk, vk)
    if c.actuator == ACTUATOR_VELOCITY_LAG:
        return lag_rates(s, u_r, u_l, c)
    w_r, w_l = wheel_speeds(s[V], s[OMEGA], c.R, c.L)
    tau_r, tau_l = wheel_drive_torques(s[I_R], s[I_L], u_r, u_l, c, w_r, w_l)
    v_dot, omega_dot = body_accelerations(s[V], s[OMEGA], tau_r - c.b * w_r, tau_l - c.b * w_l, c)
    x_dot, y_dot, theta_dot = pose_rates(s[THETA], s[V], s[OMEGA])
    friction = c.b * (w_r * w_r + w_l * w_l)
    if c.actuator == ACTUATOR_DC:
        ua_r, ua_l, i_s, dumped = driver_voltages(u_r, u_l, s[I_R], s[I_L], w_r, w_l, c)
        di_r = current_rate(ua_r, s[I_R], w_r, c)
        di_l = current_rate(ua_l, s[I_L], w_l, c)
        power = ua_r * s[I_R] + ua_l * s[I_L]
        copper = c.R_a * (s[I_R] * s[I_R] + s[I_L] * s[I_L])
        motor = (c.k_tau / c.eta) * (s[I_R] * w_r + s[I_L] * w_l)     # N K_t Σ i_j ω_j
        gear = motor - (tau_r * w_r + tau_l * w_l)
        supply = c.R_s * i_s * i_s
    else:
        di_r = di_l = power = copper = gear = supply = dumped = 0.0
    return (x_dot, y_dot, theta_dot, v_dot, omega_dot, di_r, di_l, s[V], power, copper, gear, friction, supply,
            dumped, tau_r * tau_r, tau_l * tau_l, s[I_R] * s[I_R], s[I_L] * s[I_L], 0.0, 0.0, 0.0, 0.0)


_velocity_rates = state_function("_velocity_rates", "xk, yk, thk, vk", "xk, yk, thk, 0.0, 0.0, 0.0, 0.0, vk"
                             + ", 0.0" * (N_STATE - 8))
_tuple = state_function("_tuple", "s", ", ".join(f"s[{j}]" for j in range(N_STATE)))


@jit_inline
def plant_rhs(s, u, c, out):
    """Write ``ds/dt`` of the kernel state (N_STATE,) into ``out`` for the input ``u`` (2,),
    held (the array form of :func:`plant_rates`)."""
    d = plant_rates(_tuple(s), u[0], u[1], c)
    for j in range(N_STATE):
        out[j] = d[j]


@jit_inline
def peaks(s, u_r, u_l, c):
    """``(|τ_R|, |τ_L|, |i_R|, |i_L|)`` of the kernel state ``s`` under the held command."""
    w_r, w_l = wheel_speeds(s[V], s[OMEGA], c.R, c.L)
    tau_r, tau_l = wheel_drive_torques(s[I_R], s[I_L], u_r, u_l, c, w_r, w_l)
    return abs(tau_r), abs(tau_l), abs(s[I_R]), abs(s[I_L])


@jit_inline
def track_peaks(s, u_r, u_l, c):
    """The kernel state (array, in place) with its peaks raised to the present ``|τ|, |i|``:
    called at every sample and after every integrator step."""
    p = peaks(s, u_r, u_l, c)
    for j in range(4):
        s[TAU_PEAK + j] = max(s[TAU_PEAK + j], p[j])


#: ``plant_rk4_step(s, u_r, u_l, c, h)``: one classical RK4 step [s] of the plant alone, the
#: command held; ``s`` and the result are N_STATE-tuples (the peaks not yet raised:
#: :func:`peaks`). Generated from the ``"rk4"`` tableau that the single-run loop steps with
#: (:func:`ddmr.sim.integrators.tuple_step`: the same operations, ``tests/model`` checks
#: it bit for bit), on scalars, so that a loop over runs vectorises.
plant_rk4_step = tuple_step("plant_rk4_step", INTEGRATORS["rk4"], plant_rates, N_STATE, "u_r, u_l, c")


def plant_derivative(state, u, plant: Plant) -> np.ndarray:
    """``ds/dt`` for one state of ``plant.n_state`` entries and input ``u`` (2,), e.g. for scipy.

    >>> float(plant_derivative(np.zeros(7), [12.0, 12.0], Plant())[5])   # di_R/dt = U/L_a
    6000.0
    """
    s = np.zeros(N_STATE)
    s[: plant.n_state] = np.asarray(state, dtype=float)
    out = np.empty(N_STATE)
    plant_rhs(s, np.asarray(u, dtype=float), plant.consts(), out)
    return out[: plant.n_state]
