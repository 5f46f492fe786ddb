"""The plant: body dynamics, kinematics and one of three actuator models.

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
kinematic unicycle, for ideal velocity tracking (``velocity_loop = "none"``).
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from .._jit import jit_inline
from .._vecmath import SINCOS_MAX_ABS
from .dynamics import body_accelerations, generalized_inertias
from .kinematics import pose_rates, wheel_speeds
from .motor import current_rate, saturate
from .params import MotorParams, RobotParams, _check

class StateVar(NamedTuple):
    """One entry of the kernel state: its label and unit, the bound beyond which a run has
    diverged (``math.inf``: none), whether the plant's physical state has it (logged as a
    signal), and whether a controller may measure it."""

    label: str
    unit: str
    bound: float = math.inf
    physical: bool = True
    measured: bool = True
    description: str = ""


#: The kernel state, declared once: every engine's layout, the logged state signals, what a
#: controller measures and the divergence bounds come from here.
KERNEL_STATE = (
    StateVar("x", "m", description="position of C, the axle midpoint"),
    StateVar("y", "m"),
    StateVar("theta", "rad", SINCOS_MAX_ABS, description="heading, integrated (not wrapped)"),
    StateVar("v", "m/s", 50.0, description="forward speed of C"),
    StateVar("omega", "rad/s", 500.0, description="yaw rate"),
    StateVar("i_R", "A", 1000.0, description="armature currents (DC motors only)"),
    StateVar("i_L", "A", 1000.0),
    StateVar("odo", "m", physical=False, description="odometer ∫ v dt: the wheel angles are (odo ± L θ)/R"),
    StateVar("electrical_energy", "J", physical=False, measured=False, description="∫ Σ u_j i_j dt"),
    StateVar("copper_loss", "J", physical=False, measured=False, description="∫ Σ R_a i_j² dt"),
)
X, Y, THETA, V, OMEGA, I_R, I_L, ODO, ENERGY, COPPER = (
    [v.label for v in KERNEL_STATE].index(n) for n in
    ("x", "y", "theta", "v", "omega", "i_R", "i_L", "odo", "electrical_energy", "copper_loss"))
N_STATE = len(KERNEL_STATE)
STATE_LABELS = tuple(v.label for v in KERNEL_STATE if v.physical)
STATE_UNITS = tuple(v.unit for v in KERNEL_STATE if v.physical)
N_MEASURED = sum(v.measured for v in KERNEL_STATE)   # a controller sees the first N_MEASURED
STATE_BOUNDS = tuple(v.bound for v in KERNEL_STATE)

ACTUATOR_DC = 0        # the ``kind`` of DCMotors, IdealTorque and IdealVelocity in the compiled rates
ACTUATOR_TORQUE = 1
ACTUATOR_VELOCITY = 2


class PlantConsts(NamedTuple):
    """Flat constants of the plant for the compiled kernels (built by :meth:`Plant.consts`;
    ``u_max`` is inf for ideal velocity)."""

    actuator: int   # ACTUATOR_DC, ACTUATOR_TORQUE or ACTUATOR_VELOCITY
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


#: The axis label and the plural name of each actuator kind's wheel inputs, for plots
#: (``f"Wheel {name}"``).
INPUT_AXIS = {"dc": ("voltage [V]", "voltages"), "torque": ("torque command [N m]", "torque commands"),
              "velocity": ("wheel speed command [rad/s]", "speed commands")}


def input_axis(kinds) -> tuple[str, str]:
    """:data:`INPUT_AXIS` of the actuator kinds ``kinds`` together (joined by "or" where they differ)."""
    found = [INPUT_AXIS[k] for k in dict.fromkeys(kinds)] or [INPUT_AXIS["dc"]]
    return " or ".join(a for a, _ in found), " or ".join(b for _, b in found)


class Actuator:
    """What drives the wheels, declared for the engines: ``kind`` (the branch of the compiled
    rates, :func:`plant_rates`), the physical states it adds (``n_state``: the first entries
    of :data:`KERNEL_STATE`), its inputs and their unit, and ``input_limit``."""

    name: str
    kind: int
    n_state: int
    inputs: tuple[str, str]
    input_unit: str

    @property
    def input_limit(self) -> float:
        raise NotImplementedError


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class DCMotors(Actuator):
    """Two armature-voltage-controlled DC motors; input ``(u_R, u_L)`` [V]."""

    motor: MotorParams = MotorParams()
    name = "dc"
    kind = 0
    n_state = 7
    inputs = ("u_R", "u_L")
    input_unit = "V"

    @property
    def input_limit(self) -> float:
        return self.motor.supply_voltage_v


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class IdealTorque(Actuator):
    """Ideal current-controlled drives: the commanded wheel torque acts at once, within ``±torque_limit_nm``.

    The default limit, 1.9 N m, is about the stall torque of the default (assumed) DC motor.
    """

    torque_limit_nm: float = 1.9
    name = "torque"
    kind = 1
    n_state = 5
    inputs = ("tau_R", "tau_L")
    input_unit = "N m"

    @property
    def input_limit(self) -> float:
        return self.torque_limit_nm

    def __post_init__(self) -> None:
        _check(self, "torque_limit_nm", positive=True, unit="N m")


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class IdealVelocity(Actuator):
    """Ideal velocity-controlled wheels: each wheel turns at its commanded speed ``(ω_R, ω_L)``
    [rad/s] at once, so the body moves at ``v = R (ω_R + ω_L)/2``, ``ω = R (ω_R − ω_L)/(2L)``
    (the kinematic unicycle; the body's dynamics and the motors are not simulated, a payload
    changes nothing). What ``velocity_loop = "none"`` drives: ideal velocity tracking, the
    baseline that shows a tracking law alone."""

    name = "velocity"
    kind = 2
    n_state = 5
    inputs = ("w_R", "w_L")
    input_unit = "rad/s"

    @property
    def input_limit(self) -> float:
        return math.inf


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
    actuator: DCMotors | IdealTorque | IdealVelocity = DCMotors()

    def __post_init__(self) -> None:
        if not isinstance(self.robot, RobotParams):
            raise TypeError(f"`robot` must be a RobotParams, got {type(self.robot).__name__}.")
        if not isinstance(self.actuator, Actuator):
            raise TypeError(
                f"`actuator` must be DCMotors, IdealTorque or IdealVelocity, got {type(self.actuator).__name__}.")

    @property
    def is_dc(self) -> bool:
        return isinstance(self.actuator, DCMotors)

    @property
    def is_velocity(self) -> bool:
        """Whether the wheels are ideal velocity sources (:class:`IdealVelocity`)."""
        return isinstance(self.actuator, IdealVelocity)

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
        return PlantConsts(self.actuator.kind, r.chassis_mass_kg * r.com_offset_m, M_v, M_w,
                           r.wheel_radius_m, r.half_track_m, 1.0, 1.0, 0.0, 0.0, 0.0,
                           self.actuator.input_limit)


@jit_inline
def wheel_drive_torques(i_r, i_l, u_r, u_l, c):
    """Torques ``(τ_R, τ_L)`` [N m] the actuators put on the wheels (before friction), from
    the currents [A] (DC motors) or the raw commands [N m] (ideal torque); 0 for ideal
    velocity (whose wheels feel no dynamics)."""
    if c.actuator == ACTUATOR_DC:
        return c.k_tau * i_r, c.k_tau * i_l
    if c.actuator == ACTUATOR_VELOCITY:
        return 0.0, 0.0
    return saturate(u_r, c.u_max), saturate(u_l, c.u_max)


@jit_inline
def commanded_velocity(u_r, u_l, c):
    """``(v, ω)`` [m/s, rad/s] of wheels turning at ``(u_r, u_l)`` [rad/s] (ideal velocity)."""
    return 0.5 * c.R * (u_r + u_l), 0.5 * c.R * (u_r - u_l) / c.L


@jit_inline
def drive_torques(s, u, c):
    """:func:`wheel_drive_torques` of a kernel state ``s`` and command ``u`` (2,)."""
    return wheel_drive_torques(s[I_R], s[I_L], u[0], u[1], c)


@jit_inline
def plant_rates(s, u_r, u_l, c):
    """``ds/dt`` of the kernel state ``s`` (an N_STATE-tuple) for the raw command
    ``(u_r, u_l)``, held; saturation (``±c.u_max``) is applied here. Returns an
    N_STATE-tuple: the rates of the state, of the odometer (``v``), of the electrical
    energy (``Σ u_j i_j`` [W]) and of the copper loss (``Σ R_a i_j²`` [W]).

    With ideal velocity (:class:`IdealVelocity`) the pose moves at the commanded wheel
    speeds and ``v, ω`` do not change (the engines set them to the command at each sample).

    Plain arithmetic on scalars (:func:`ddmr._vecmath.sincos` for the heading), so that
    the batch engine's loop over runs compiles to SIMD code.
    """
    if c.actuator == ACTUATOR_VELOCITY:
        vk, wk = commanded_velocity(u_r, u_l, c)
        xk, yk, thk = pose_rates(s[THETA], vk, wk)
        return xk, yk, thk, 0.0, 0.0, 0.0, 0.0, vk, 0.0, 0.0
    w_r, w_l = wheel_speeds(s[V], s[OMEGA], c.R, c.L)
    tau_r, tau_l = wheel_drive_torques(s[I_R], s[I_L], u_r, u_l, c)
    v_dot, omega_dot = body_accelerations(s[V], s[OMEGA], tau_r - c.b * w_r, tau_l - c.b * w_l, c)
    x_dot, y_dot, theta_dot = pose_rates(s[THETA], s[V], s[OMEGA])
    if c.actuator == ACTUATOR_DC:
        ua_r = saturate(u_r, c.u_max)
        ua_l = saturate(u_l, c.u_max)
        di_r = current_rate(ua_r, s[I_R], w_r, c)
        di_l = current_rate(ua_l, s[I_L], w_l, c)
        power = ua_r * s[I_R] + ua_l * s[I_L]
        copper = c.R_a * (s[I_R] * s[I_R] + s[I_L] * s[I_L])
    else:
        di_r = 0.0
        di_l = 0.0
        power = 0.0
        copper = 0.0
    return x_dot, y_dot, theta_dot, v_dot, omega_dot, di_r, di_l, s[V], power, copper


@jit_inline
def plant_rhs(s, u, c, out):
    """Write ``ds/dt`` of the kernel state (N_STATE,) into ``out`` for the input ``u`` (2,),
    held (the array form of :func:`plant_rates`)."""
    d = plant_rates((s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], s[9]), u[0], u[1], c)
    for j in range(N_STATE):
        out[j] = d[j]


@jit_inline
def _stage(y, h, k):
    return (y[0] + h * k[0], y[1] + h * k[1], y[2] + h * k[2], y[3] + h * k[3],
            y[4] + h * k[4], y[5] + h * k[5], y[6] + h * k[6], y[7] + h * k[7],
            y[8] + h * k[8], y[9] + h * k[9])


@jit_inline
def _scaled(a, k):
    return (a * k[0], a * k[1], a * k[2], a * k[3], a * k[4], a * k[5], a * k[6], a * k[7],
            a * k[8], a * k[9])


_B1, _B2 = 1.0 / 6.0, 1.0 / 3.0


@jit_inline
def plant_rk4_step(s, u_r, u_l, c, h):
    """One classical RK4 step [s] of the plant alone, the command held; ``s`` and the
    result are N_STATE-tuples.

    The same floating-point operations, in the same order, as the generic Butcher-tableau
    step of :mod:`ddmr.sim.integrators` with ``"rk4"`` (``tests/model`` checks it bit for
    bit), on scalars, so that a loop over runs vectorises.
    """
    k1 = plant_rates(s, u_r, u_l, c)
    k2 = plant_rates(_stage(s, h, _scaled(0.5, k1)), u_r, u_l, c)
    k3 = plant_rates(_stage(s, h, _scaled(0.5, k2)), u_r, u_l, c)
    k4 = plant_rates(_stage(s, h, k3), u_r, u_l, c)
    acc = (_B1 * k1[0] + _B2 * k2[0] + _B2 * k3[0] + _B1 * k4[0],
           _B1 * k1[1] + _B2 * k2[1] + _B2 * k3[1] + _B1 * k4[1],
           _B1 * k1[2] + _B2 * k2[2] + _B2 * k3[2] + _B1 * k4[2],
           _B1 * k1[3] + _B2 * k2[3] + _B2 * k3[3] + _B1 * k4[3],
           _B1 * k1[4] + _B2 * k2[4] + _B2 * k3[4] + _B1 * k4[4],
           _B1 * k1[5] + _B2 * k2[5] + _B2 * k3[5] + _B1 * k4[5],
           _B1 * k1[6] + _B2 * k2[6] + _B2 * k3[6] + _B1 * k4[6],
           _B1 * k1[7] + _B2 * k2[7] + _B2 * k3[7] + _B1 * k4[7],
           _B1 * k1[8] + _B2 * k2[8] + _B2 * k3[8] + _B1 * k4[8],
           _B1 * k1[9] + _B2 * k2[9] + _B2 * k3[9] + _B1 * k4[9])
    return _stage(s, h, acc)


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
