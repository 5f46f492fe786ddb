"""A figure-eight: the lemniscate of Gerono, ``x = a sin φ``, ``y = (a/2) sin 2φ``, ``φ = 2π t / T``.

Its speed never vanishes (``ẋ`` and ``ẏ`` are never zero together), so the heading is
always defined.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .._params import check_params, param
from .base import FlatOutputs, Trajectory


@dataclasses.dataclass(frozen=True, kw_only=True)
class FigureEight(Trajectory):
    """Figure-eight of half-width ``size_m`` about ``(cx_m, cy_m)``, one lap every ``period_s``.

    >>> r = FigureEight(size_m=2.0, period_s=20.0).sample(0.0)
    >>> round(float(r[2]), 4)   # starts heading at 45 degrees
    0.7854
    """

    size_m: float = param(2.0, unit="m", description="half-width", gt=0)
    period_s: float = param(20.0, unit="s", description="time for one lap", gt=0)
    cx_m: float = param(0.0, unit="m", description="centre x")
    cy_m: float = param(0.0, unit="m", description="centre y")

    def __post_init__(self) -> None:
        check_params(self)

    def flat_outputs(self, t_s):
        t = np.asarray(t_s, dtype=float)
        a, k = self.size_m, 2.0 * math.pi / self.period_s
        s1, c1 = np.sin(k * t), np.cos(k * t)
        s2, c2 = np.sin(2 * k * t), np.cos(2 * k * t)
        return FlatOutputs(self.cx_m + a * s1, self.cy_m + 0.5 * a * s2,
                           a * k * c1, a * k * c2, -a * k ** 2 * s1, -2 * a * k ** 2 * s2,
                           -a * k ** 3 * c1, -4 * a * k ** 3 * c2)
