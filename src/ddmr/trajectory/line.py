"""A straight line at constant speed."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .._params import check_params, param
from .base import FlatOutputs, Trajectory, constant_like


@dataclasses.dataclass(frozen=True, kw_only=True)
class Line(Trajectory):
    """Straight line from ``(x0_m, y0_m)`` along ``heading_rad`` at ``speed_m_s`` (> 0).

    >>> Line(speed_m_s=2.0).sample(1.5)[:4].tolist()
    [3.0, 0.0, 0.0, 2.0]
    """

    x0_m: float = param(0.0, unit="m", description="start x")
    y0_m: float = param(0.0, unit="m", description="start y")
    heading_rad: float = param(0.0, unit="rad", description="direction")
    speed_m_s: float = param(1.0, unit="m/s", description="speed", gt=0)

    def __post_init__(self) -> None:
        check_params(self)

    def flat_outputs(self, t_s):
        t = np.asarray(t_s, dtype=float)
        c, s = math.cos(self.heading_rad), math.sin(self.heading_rad)
        v = self.speed_m_s
        zero = np.zeros_like(t)
        return FlatOutputs(self.x0_m + v * c * t, self.y0_m + v * s * t,
                           constant_like(v * c, t), constant_like(v * s, t), zero, zero, zero, zero)
