"""Robot model: parameters, kinematics, reduced Lagrange dynamics, DC motors, the plant."""

from .dynamics import effective_wheel_inertia_kgm2, generalized_inertias, kinetic_energy_j
from .params import MOTOR_ASSUMPTION_NOTE, MotorParams, Payload, RobotParams
from .plant import STATE_LABELS, STATE_UNITS, DCMotors, IdealTorque, IdealVelocity, Plant, plant_derivative

__all__ = [
    "MOTOR_ASSUMPTION_NOTE", "STATE_LABELS", "STATE_UNITS", "DCMotors", "IdealTorque", "IdealVelocity",
    "MotorParams", "Payload", "Plant", "RobotParams", "effective_wheel_inertia_kgm2",
    "generalized_inertias", "kinetic_energy_j", "plant_derivative",
]
