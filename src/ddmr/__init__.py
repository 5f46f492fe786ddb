"""ddmr: trajectory tracking of differential-drive mobile robots.

Kinematics, reduced Lagrange dynamics and DC motors; kinematic backstepping with PID or
sliding-mode velocity loops; a compiled fixed-step simulator; and the reproduction of
Yiğit & Sezgin (2023), "Trajectory Tracking via Backstepping Controller with PID or SMC
for Mobile Robots", Sakarya Univ. J. Sci. 27(1).
"""

__version__ = "0.1.0"

from .control import (Backstepping, PIDGains, PIDVelocity, SlidingModeVelocity,  # noqa: E402
                      TrackingController, make_controller)
from .model import DCMotors, IdealTorque, MotorParams, Payload, Plant, RobotParams  # noqa: E402
from .sim import SimResult, Status, replay, simulate  # noqa: E402
from .trajectory import Circle, FigureEight, Line, SineThenLine, Trajectory, Waypoints  # noqa: E402

__all__ = [
    "Backstepping", "Circle", "DCMotors", "FigureEight", "IdealTorque", "Line", "MotorParams",
    "PIDGains", "PIDVelocity", "Payload", "Plant", "RobotParams", "SimResult", "SineThenLine",
    "SlidingModeVelocity", "Status", "TrackingController", "Trajectory", "Waypoints",
    "__version__", "make_controller", "replay", "simulate",
]
