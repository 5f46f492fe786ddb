"""A circle at constant speed."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .base import FlatOutputs, Trajectory


@dataclasses.dataclass(frozen=True, kw_only=True)
class Circle(Trajectory):
    """Circle of ``radius_m`` about ``(cx_m, cy_m)`` at ``speed_m_s``, counter-clockwise unless
    ``clockwise``; it starts at angle ``phase_rad`` on the circle.

    >>> r = Circle(radius_m=2.0, speed_m_s=1.0).sample(0.0)
    >>> [round(float(v), 6) for v in r[3:5]]   # v_r, ω_r = v/r
    [1.0, 0.5]
    """

    radius_m: float = 1.0
    speed_m_s: float = 1.0
    cx_m: float = 0.0
    cy_m: float = 0.0
    phase_rad: float = -math.pi / 2
    clockwise: bool = False

    def __post_init__(self) -> None:
        for name in ("radius_m", "speed_m_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"`{name}` must be finite and > 0, got {value!r}.")
        for name in ("cx_m", "cy_m", "phase_rad"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"`{name}` must be finite, got {getattr(self, name)!r}.")

    def flat_outputs(self, t_s):
        t = np.asarray(t_s, dtype=float)
        r = self.radius_m
        w = (-1.0 if self.clockwise else 1.0) * self.speed_m_s / r
        a = self.phase_rad + w * t
        c, s = np.cos(a), np.sin(a)
        return FlatOutputs(self.cx_m + r * c, self.cy_m + r * s,
                           -r * w * s, r * w * c, -r * w ** 2 * c, -r * w ** 2 * s,
                           r * w ** 3 * s, -r * w ** 3 * c)
