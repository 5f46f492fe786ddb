"""Controllers: the tracking laws and the velocity loops of the registries.

A velocity loop or a tracking law is one class on the protocol of
:mod:`ddmr.control.protocol`; those that ship with ddmr are registered on import, a
user's own loop with :func:`ddmr.control.register` (or named in a scenario as
``"FILE.py:CLASS"``).
"""

# ddmr's own loops and laws, registered in this order (their kind in the shared kernel)
from .pid import PIDGains, PIDVelocity  # noqa: I001
from .sliding_mode import SlidingModeVelocity
from .super_twisting import SuperTwistingVelocity
from .computed_torque import ComputedTorqueVelocity
from .ideal import IdealVelocityLoop
from .backstepping import Backstepping
from .ramsete import Ramsete
from .ltv_lqr import LTVLQR
from .pure_pursuit import PurePursuit
from .nmpc import NonlinearMPC
from .gains import GAIN_SETS, LOOPS, make_controller
from .protocol import (N_LOOP_STATE, REGISTRY, TRACKING_REGISTRY, TrackingLaw, VelocityLoop, get_loop,
                       get_tracking, param, register, register_tracking)
from .tracking import INFO_LABELS, TrackingController

__all__ = ["GAIN_SETS", "INFO_LABELS", "LOOPS", "LTVLQR", "N_LOOP_STATE", "NonlinearMPC", "REGISTRY", "TRACKING_REGISTRY",
           "Backstepping", "ComputedTorqueVelocity", "IdealVelocityLoop", "PIDGains", "PIDVelocity", "PurePursuit", "Ramsete",
           "SlidingModeVelocity",
           "SuperTwistingVelocity", "TrackingController", "TrackingLaw", "VelocityLoop", "get_loop",
           "get_tracking", "make_controller", "param", "register", "register_tracking"]
