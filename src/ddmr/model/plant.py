"""The plant: body dynamics, kinematics and one of two actuator models.

State (named by :data:`STATE_LABELS`)::

    s = (x_m, y_m, theta_rad, v_m_s, omega_rad_s, i_R_a, i_L_a)

Inside the kernels an eighth entry, the odometer ``∫ v dt`` [m], rides along: with ``θ``
it gives the wheel angles ``φ_R,L = (odo ± L θ)/R`` that encoders measure.

With :class:`DCMotors` the input is the pair of armature voltages ``(u_R, u_L)`` [V],
saturated at ``±U_max``. With :class:`IdealTorque` (a current-controlled drive) the input
is the pair of wheel torques ``(τ_R, τ_L)`` [N m], limited to ``±τ_max``; the currents
are then not states (they stay 0 and are dropped from outputs).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from .._jit import jit_inline
from .dynamics import body_accelerations, generalized_inertias
from .kinematics import pose_rates, wheel_speeds
from .motor import current_rate, saturate
from .params import MotorParams, RobotParams, _check

X, Y, THETA, V, OMEGA, I_R, I_L, ODO = range(8)
STATE_LABELS = ("x", "y", "theta", "v", "omega", "i_R", "i_L")
STATE_UNITS = ("m", "m", "rad", "m/s", "rad/s", "A", "A")
N_STATE = 8     # kernel state: the 7 above and the odometer

ACTUATOR_DC = 0
ACTUATOR_TORQUE = 1


class PlantConsts(NamedTuple):
    """Flat constants of the plant for the compiled kernels (built by :meth:`Plant.consts`)."""

    actuator: int   # ACTUATOR_DC or ACTUATOR_TORQUE
    m_c_d: float    # m_c d [kg m]
    M_v: float      # m + 2 I_w / R^2 [kg]
    M_w: float      # I + 2 L^2 I_w / R^2 [kg m^2]
    R: float        # wheel radius [m]
    L: float        # half track [m]
    R_a: float      # armature resistance [ohm]
    L_a: float      # armature inductance [H]
    k_tau: float    # eta N K_t [N m/A]
    k_emf: float    # K_b N [V s/rad]
    b: float        # viscous wheel friction [N m s/rad]
    u_max: float    # supply voltage [V] (DC) or torque limit [N m] (torque)


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class DCMotors:
    """Two armature-voltage-controlled DC motors; input ``(u_R, u_L)`` [V]."""

    motor: MotorParams = MotorParams()
    name = "dc"


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class IdealTorque:
    """Ideal current-controlled drives: the commanded wheel torque acts at once, within ``±torque_limit_nm``.

    The default limit, 1.9 N m, is about the stall torque of the default (assumed) DC motor.
    """

    torque_limit_nm: float = 1.9
    name = "torque"

    def __post_init__(self) -> None:
        _check(self, "torque_limit_nm", positive=True, unit="N m")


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
    actuator: DCMotors | IdealTorque = DCMotors()

    def __post_init__(self) -> None:
        if not isinstance(self.robot, RobotParams):
            raise TypeError(f"`robot` must be a RobotParams, got {type(self.robot).__name__}.")
        if not isinstance(self.actuator, (DCMotors, IdealTorque)):
            raise TypeError(
                f"`actuator` must be DCMotors or IdealTorque, got {type(self.actuator).__name__}.")

    @property
    def is_dc(self) -> bool:
        return isinstance(self.actuator, DCMotors)

    @property
    def n_state(self) -> int:
        """Number of physical states: 7 with DC motors, 5 with ideal torque."""
        return 7 if self.is_dc else 5

    @property
    def state_labels(self) -> tuple[str, ...]:
        return STATE_LABELS[: self.n_state]

    @property
    def input_labels(self) -> tuple[str, str]:
        return ("u_R", "u_L") if self.is_dc else ("tau_R", "tau_L")

    @property
    def input_limit(self) -> float:
        """``U_max`` [V] with DC motors, ``τ_max`` [N m] with ideal torque."""
        if self.is_dc:
            return self.actuator.motor.supply_voltage_v
        return self.actuator.torque_limit_nm

    @property
    def motor(self) -> MotorParams | None:
        return self.actuator.motor if self.is_dc else None

    def with_payload(self, mass_kg: float, offset_m: float = 0.0) -> Plant:
        """This plant with ``mass_kg`` added ``offset_m`` ahead of the chassis' centre of mass."""
        return dataclasses.replace(self, robot=self.robot.with_payload(mass_kg, offset_m))

    def consts(self) -> PlantConsts:
        """The flat constants the compiled kernels use."""
        r = self.robot
        M_v, M_w = generalized_inertias(r, self.motor)
        if self.is_dc:
            m = self.actuator.motor
            return PlantConsts(ACTUATOR_DC, r.chassis_mass_kg * r.com_offset_m, M_v, M_w,
                               r.wheel_radius_m, r.half_track_m, m.armature_resistance_ohm,
                               m.armature_inductance_h,
                               m.gear_efficiency * m.gear_ratio * m.torque_constant_nm_a,
                               m.back_emf_constant_v_s_rad * m.gear_ratio,
                               m.viscous_friction_nm_s_rad, m.supply_voltage_v)
        return PlantConsts(ACTUATOR_TORQUE, r.chassis_mass_kg * r.com_offset_m, M_v, M_w,
                           r.wheel_radius_m, r.half_track_m, 1.0, 1.0, 0.0, 0.0, 0.0,
                           self.actuator.torque_limit_nm)


@jit_inline
def drive_torques(s, u, c):
    """Torques ``(τ_R, τ_L)`` [N m] the actuators put on the wheels (before friction)."""
    if c.actuator == ACTUATOR_DC:
        return c.k_tau * s[I_R], c.k_tau * s[I_L]
    return saturate(u[0], c.u_max), saturate(u[1], c.u_max)


@jit_inline
def plant_rhs(s, u, c, out):
    """Write ``ds/dt`` of the kernel state (8,) into ``out`` for the input ``u`` (2,), held.

    ``u`` is the raw command; saturation (``±c.u_max``) is applied here.
    """
    w_r, w_l = wheel_speeds(s[V], s[OMEGA], c.R, c.L)
    tau_r, tau_l = drive_torques(s, u, c)
    v_dot, omega_dot = body_accelerations(s[V], s[OMEGA], tau_r - c.b * w_r, tau_l - c.b * w_l, c)
    out[X], out[Y], out[THETA] = pose_rates(s[THETA], s[V], s[OMEGA])
    out[V] = v_dot
    out[OMEGA] = omega_dot
    if c.actuator == ACTUATOR_DC:
        out[I_R] = current_rate(saturate(u[0], c.u_max), s[I_R], w_r, c)
        out[I_L] = current_rate(saturate(u[1], c.u_max), s[I_L], w_l, c)
    else:
        out[I_R] = 0.0
        out[I_L] = 0.0
    out[ODO] = s[V]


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
