"""Controllers: kinematic backstepping and the velocity loops of the registry.

A velocity loop is one class on the protocol of :mod:`ddmr.control.protocol`; the loops
that ship with ddmr are registered on import, a user's own with
:func:`ddmr.control.register` (or named in a scenario as ``"FILE.py:CLASS"``).
"""

# ddmr's own loops, registered in this order (their kind in the shared kernel)
from .pid import PIDGains, PIDVelocity  # noqa: I001
from .sliding_mode import SlidingModeVelocity
from .super_twisting import SuperTwistingVelocity
from .computed_torque import ComputedTorqueVelocity
from .backstepping import Backstepping
from .gains import GAIN_SETS, LOOPS, make_controller
from .protocol import N_LOOP_STATE, REGISTRY, VelocityLoop, get_loop, param, register
from .tracking import INFO_LABELS, TrackingController

__all__ = ["GAIN_SETS", "INFO_LABELS", "LOOPS", "N_LOOP_STATE", "REGISTRY", "Backstepping",
           "ComputedTorqueVelocity", "PIDGains", "PIDVelocity", "SlidingModeVelocity", "SuperTwistingVelocity",
           "TrackingController", "VelocityLoop", "get_loop", "make_controller", "param", "register"]
