"""A circle at constant speed."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .._params import check_params, param
from .base import FlatOutputs, Trajectory


@dataclasses.dataclass(frozen=True, kw_only=True)
class Circle(Trajectory):
    """Circle of ``radius_m`` about ``(cx_m, cy_m)`` at ``speed_m_s``, counter-clockwise unless
    ``clockwise``; it starts at angle ``phase_rad`` on the circle.

    >>> r = Circle(radius_m=2.0, speed_m_s=1.0).sample(0.0)
    >>> [round(float(v), 6) for v in r[3:5]]   # v_r, ω_r = v/r
    [1.0, 0.5]
    """

    radius_m: float = param(1.0, unit="m", description="radius", gt=0)
    speed_m_s: float = param(1.0, unit="m/s", description="speed", gt=0)
    cx_m: float = param(0.0, unit="m", description="centre x")
    cy_m: float = param(0.0, unit="m", description="centre y")
    phase_rad: float = param(-math.pi / 2, unit="rad", description="start angle on the circle")
    clockwise: bool = param(False, description="direction of travel")

    def __post_init__(self) -> None:
        check_params(self)

    def flat_outputs(self, t_s):
        t = np.asarray(t_s, dtype=float)
        r = self.radius_m
        w = (-1.0 if self.clockwise else 1.0) * self.speed_m_s / r
        a = self.phase_rad + w * t
        c, s = np.cos(a), np.sin(a)
        return FlatOutputs(self.cx_m + r * c, self.cy_m + r * s,
                           -r * w * s, r * w * c, -r * w ** 2 * c, -r * w ** 2 * s,
                           r * w ** 3 * s, -r * w ** 3 * c)
