"""Reference trajectories with flatness-based feed-forward (SPEC §2).

The names below are imported on first use (PEP 562): the scenario's schema, which reads the
analytic paths' declarations, does not import the waypoint planner (and scipy with it).
"""

from .._lazy import exports

_WHERE = {"REF_LABELS": "base", "FlatOutputs": "base", "Trajectory": "base", "Circle": "circle",
          "FigureEight": "lemniscate", "Line": "line", "SineThenLine": "sine_then_line", "Waypoints": "waypoints"}

__all__ = sorted(_WHERE)


__getattr__, __dir__ = exports(__name__, _WHERE)
