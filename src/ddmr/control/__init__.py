"""Controllers: kinematic backstepping and the PID / sliding-mode velocity loops."""

from .backstepping import Backstepping
from .gains import GAIN_SETS, LOOPS, make_controller
from .pid import PIDGains, PIDVelocity
from .sliding_mode import SlidingModeVelocity
from .tracking import INFO_LABELS, TrackingController

__all__ = ["GAIN_SETS", "INFO_LABELS", "LOOPS", "Backstepping", "PIDGains", "PIDVelocity",
           "SlidingModeVelocity", "TrackingController", "make_controller"]
