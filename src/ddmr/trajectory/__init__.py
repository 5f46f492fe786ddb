"""Reference trajectories with flatness-based feed-forward (SPEC §2).

The names below are imported on first use (PEP 562), and the waypoint planner imports scipy
only when it plans a path: the scenario's schema, which reads the paths' declarations,
imports neither the paths it does not use nor scipy.
"""

from .._lazy import exports

_WHERE = {"REF_LABELS": "base", "FlatOutputs": "base", "Trajectory": "base", "Circle": "circle",
          "FigureEight": "lemniscate", "Line": "line", "SineThenLine": "sine_then_line", "Waypoints": "waypoints"}

__all__ = sorted(_WHERE)


__getattr__, __dir__ = exports(__name__, _WHERE)
