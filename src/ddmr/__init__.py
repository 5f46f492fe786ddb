"""ddmr: trajectory tracking of differential-drive mobile robots.

Kinematics, reduced Lagrange dynamics and DC motors; kinematic backstepping with PID or
sliding-mode velocity loops; a compiled fixed-step simulator; and the reproduction of
Yiğit & Sezgin (2023), "Trajectory Tracking via Backstepping Controller with PID or SMC
for Mobile Robots", Sakarya Univ. J. Sci. 27(1).

The names below are imported on first use (PEP 562), so that ``import ddmr`` and the
command line start without compiling or importing the numerical stack.
"""

from ._lazy import exports

__version__ = "0.1.0"
#: Whether a first run says on stderr that it compiles the kernels (the command line sets it).
ANNOUNCE_COMPILES = False
#: Whether importing a user's velocity loop says so on stderr (the command line sets it).
ANNOUNCE_USER_CODE = False

_EXPORTS = {
    "control": ("Backstepping", "PIDGains", "PIDVelocity", "SlidingModeVelocity", "TrackingController",
                "make_controller"),
    "model": ("DCMotors", "IdealTorque", "IdealVelocity", "MotorParams", "Payload", "Plant", "RobotParams"),
    "sim": ("SimResult", "Status", "replay", "simulate"),
    "trajectory": ("Circle", "FigureEight", "Line", "SineThenLine", "Trajectory", "Waypoints"),
}
_WHERE = {name: module for module, names in _EXPORTS.items() for name in names}

__all__ = sorted([*_WHERE, "__version__"])


_SUBPACKAGES = ("analysis", "control", "model", "scenario", "sim", "sweep", "trajectory")


__getattr__, __dir__ = exports(__name__, _WHERE, _SUBPACKAGES)
