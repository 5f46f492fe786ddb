"""The paper's reference (Yiğit & Sezgin 2023, §10.1; SPEC §2).

``x_r = t, y_r = sin t`` for ``0 <= t <= 2π``, then the straight line ``x_r = t, y_r = 0``.
At ``t = 2π`` the heading steps from π/4 to 0 and ``v_r`` from √2 to 1 m/s: the
"transition zone" the paper tests.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .._params import check_params, param
from .base import FlatOutputs, Trajectory, constant_like


@dataclasses.dataclass(frozen=True, kw_only=True)
class SineThenLine(Trajectory):
    """``x = c t``, ``y = A sin t`` until ``switch_time_s``, then the line ``y = 0`` at ``ẋ = c``.

    The defaults (amplitude ``A`` = 1 m, ``x`` speed ``c`` = 1 m/s, switch at 2π s) are the
    paper's. The path is continuous only if ``switch_time_s`` is a multiple of π.

    Examples
    --------
    >>> r = SineThenLine().sample([0.0, 7.0])
    >>> [round(float(v), 4) for v in r[0, :4]], [round(float(v), 4) for v in r[1, :4]]
    ([0.0, 0.0, 0.7854, 1.4142], [7.0, 0.0, 0.0, 1.0])
    """

    amplitude_m: float = param(1.0, unit="m", symbol="A", description="", gt=0)
    x_speed_m_s: float = param(1.0, unit="m/s", symbol="c", description="speed along x", gt=0)
    switch_time_s: float = param(2.0 * math.pi, unit="s", description="time of the switch to the line", gt=0)

    def __post_init__(self) -> None:
        check_params(self)

    def flat_outputs(self, t_s):
        t = np.asarray(t_s, dtype=float)
        a, c = self.amplitude_m, self.x_speed_m_s
        on_sine = t <= self.switch_time_s
        s, co = np.sin(t), np.cos(t)
        zero = np.zeros_like(t)
        return FlatOutputs(
            x=c * t, y=np.where(on_sine, a * s, 0.0),
            dx=constant_like(c, t), dy=np.where(on_sine, a * co, 0.0),
            ddx=zero, ddy=np.where(on_sine, -a * s, 0.0),
            dddx=zero, dddy=np.where(on_sine, -a * co, 0.0))
