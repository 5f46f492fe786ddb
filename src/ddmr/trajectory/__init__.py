"""Reference trajectories with flatness-based feed-forward (SPEC §2)."""

from .base import REF_LABELS, FlatOutputs, Trajectory
from .circle import Circle
from .lemniscate import FigureEight
from .line import Line
from .sine_then_line import SineThenLine
from .waypoints import Waypoints

__all__ = ["REF_LABELS", "Circle", "FigureEight", "FlatOutputs", "Line", "SineThenLine",
           "Trajectory", "Waypoints"]
