"""What drives the wheels: the base of every actuator model and their registry.

An actuator is one frozen dataclass of its parameters, registered under its ``name`` (the
scenario's ``actuator.kind``) with :func:`register_actuator`. It declares for the engines
its ``kind`` (the branch of the compiled rates, :func:`ddmr.model.plant.plant_rates`), the
physical states it has (``n_state``: the first entries of
:data:`ddmr.model.state.KERNEL_STATE`), its inputs and their unit, its ``input_limit``,
whether those inputs are wheel speeds, and a transport delay of its commands.
"""

from __future__ import annotations

import dataclasses
import math

from .._params import check_params, param
from .params import MotorParams, SupplyParams

ACTUATOR_DC = 0        # the ``kind`` of DCMotors, IdealTorque and IdealVelocity in the compiled rates
ACTUATOR_TORQUE = 1
ACTUATOR_VELOCITY = 2

#: ``{name: class}`` of the actuator models, in registration order.
ACTUATORS: dict[str, type] = {}


class Actuator:
    """Base of every actuator model (see the module docstring)."""

    name: str
    kind: int
    n_state: int
    inputs: tuple[str, str]
    input_unit: str
    #: the axis label and the plural name of its wheel inputs, for plots
    input_axis: tuple[str, str]
    #: whether its inputs are wheel speeds [rad/s] (what ``velocity_loop = "none"`` commands)
    takes_wheel_speeds: bool = False
    #: whether a payload landing from rest changes ``(v, ω)`` (the generalized momentum
    #: conserved, :func:`ddmr.sim.inputs.landing_jump`); False for wheels that hold their speeds
    landing_jumps: bool = True
    #: the time [s] from a command to the wheels' response beginning (0: none)
    transport_delay_s: float = 0.0
    #: one line for the scenario's ``actuator.kind`` and the docs
    summary: str = ""

    @property
    def input_limit(self) -> float:
        raise NotImplementedError


def register_actuator(cls: type) -> type:
    """Add the actuator model ``cls`` under ``cls.name`` (a class decorator)."""
    if not (isinstance(cls, type) and issubclass(cls, Actuator)):
        raise TypeError(f"actuator {cls!r}: must subclass ddmr.model.actuator.Actuator")
    taken = ACTUATORS.get(cls.name)
    if taken is not None and taken is not cls:
        raise ValueError(f"actuator {cls.__qualname__}: the name {cls.name!r} is taken by {taken.__qualname__}")
    if any(c.kind == cls.kind and c is not cls for c in ACTUATORS.values()):
        raise ValueError(f"actuator {cls.__qualname__}: the kernel kind {cls.kind} is taken")
    ACTUATORS[cls.name] = cls
    return cls


@register_actuator
@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class DCMotors(Actuator):
    """Two armature-voltage-controlled DC motors behind a driver; input ``(u_R, u_L)`` [V].

    The driver limits the armature current to ``motor.current_limit_a`` (if set) and draws
    from a supply of ``motor.supply_voltage_v`` behind ``supply.internal_resistance_ohm``
    (:func:`driver_voltages`)."""

    motor: MotorParams = MotorParams()
    supply: SupplyParams = SupplyParams()
    name = "dc"
    summary = "voltage-driven DC motors behind a driver"
    kind = 0
    n_state = 7
    inputs = ("u_R", "u_L")
    input_unit = "V"
    input_axis = ("voltage [V]", "voltages")

    @property
    def input_limit(self) -> float:
        return self.motor.supply_voltage_v


@register_actuator
@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class IdealTorque(Actuator):
    """Ideal current-controlled drives: the commanded wheel torque acts at once, within ``±torque_limit_nm``.

    The default limit, 1.9 N m, is about the stall torque of the default (assumed) DC motor.
    """

    torque_limit_nm: float = param(1.9, unit="N m", gt=0, description="torque limit of the ideal drives")
    name = "torque"
    summary = "ideal current-controlled drives"
    kind = 1
    n_state = 5
    inputs = ("tau_R", "tau_L")
    input_unit = "N m"
    input_axis = ("torque command [N m]", "torque commands")

    @property
    def input_limit(self) -> float:
        return self.torque_limit_nm

    def __post_init__(self) -> None:
        check_params(self)


@register_actuator
@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class IdealVelocity(Actuator):
    """Ideal velocity-controlled wheels: each wheel turns at its commanded speed ``(ω_R, ω_L)``
    [rad/s] at once, so the body moves at ``v = R (ω_R + ω_L)/2``, ``ω = R (ω_R − ω_L)/(2L)``
    (the kinematic unicycle; the body's dynamics and the motors are not simulated, a payload
    changes nothing). What ``velocity_loop = "none"`` drives: ideal velocity tracking, the
    baseline that shows a tracking law alone."""

    name = "velocity"
    summary = ("ideal velocity-controlled wheels, the kinematic unicycle (with velocity_loop = \"none\" "
               "only)")
    kind = 2
    n_state = 5
    inputs = ("w_R", "w_L")
    input_unit = "rad/s"
    input_axis = ("wheel speed command [rad/s]", "speed commands")
    takes_wheel_speeds = True

    @property
    def input_limit(self) -> float:
        return math.inf
