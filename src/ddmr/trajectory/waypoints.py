"""A smooth path through user-given waypoints, travelled at (nearly) constant speed.

The path's shape is a natural cubic spline through the waypoints in chord length. It
is then sampled densely and re-fitted as a C² spline in *time*, each sample timed by
its arc length over ``speed_m_s``, so the reference moves at that speed to within a
fraction of a percent and passes through every waypoint. After the last waypoint the
reference goes on along the final tangent at the final speed.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.interpolate import CubicSpline

from .base import FlatOutputs, Trajectory

_PER_SEGMENT = 16


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class Waypoints(Trajectory):
    """Spline through ``points_m`` (``(n, 2)`` array, n >= 2, consecutive points distinct).

    >>> w = Waypoints(points_m=[(0, 0), (1, 0), (2, 0)], speed_m_s=0.5)
    >>> round(w.duration_s, 6), round(float(w.sample(1.0)[3]), 6)
    (4.0, 0.5)
    """

    points_m: np.ndarray
    speed_m_s: float = 0.5

    def __post_init__(self) -> None:
        pts = np.asarray(self.points_m, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError(f"`points_m` must have shape (n, 2), got shape {pts.shape}.")
        if pts.shape[0] < 2:
            raise ValueError(f"`points_m` needs at least 2 waypoints, got {pts.shape[0]}.")
        if not np.all(np.isfinite(pts)):
            raise ValueError("`points_m` must be finite.")
        seg = np.hypot(*np.diff(pts, axis=0).T)
        if np.any(seg <= 0):
            raise ValueError(f"`points_m`: waypoint {int(np.argmin(seg)) + 1} repeats the one before it.")
        if not (math.isfinite(self.speed_m_s) and self.speed_m_s > 0):
            raise ValueError(f"`speed_m_s` must be finite and > 0 [m/s], got {self.speed_m_s!r}.")
        object.__setattr__(self, "points_m", pts)
        # 1) a geometric spline through the waypoints (chord-length parameter);
        # 2) dense samples of it, timed by their arc length / speed, fitted again.
        chord = np.concatenate([[0.0], np.cumsum(seg)])
        shape = CubicSpline(chord, pts, bc_type="natural" if len(pts) > 2 else "not-a-knot")
        u = np.concatenate([np.linspace(a, b, _PER_SEGMENT, endpoint=False)
                            for a, b in zip(chord[:-1], chord[1:])] + [chord[-1:]])
        lengths = [_arc_length(shape, a, b) for a, b in zip(u[:-1], u[1:])]
        knots = np.concatenate([[0.0], np.cumsum(lengths)]) / self.speed_m_s
        object.__setattr__(self, "_spline", CubicSpline(knots, shape(u)))

    @property
    def duration_s(self) -> float:
        """Time to reach the last waypoint [s]."""
        return float(self._spline.x[-1])

    def flat_outputs(self, t_s):
        t = np.asarray(t_s, dtype=float)
        sp, t_end = self._spline, self.duration_s
        tc = np.clip(t, 0.0, t_end)
        p, dp, ddp, dddp = (sp(tc, nu) for nu in range(4))
        beyond = (t > t_end)[..., None]
        end_p, end_v = sp(t_end), sp(t_end, 1)
        p = np.where(beyond, end_p + end_v * (t - t_end)[..., None], p)
        dp = np.where(beyond, end_v, dp)
        ddp = np.where(beyond, 0.0, ddp)
        dddp = np.where(beyond, 0.0, dddp)
        return FlatOutputs(p[..., 0], p[..., 1], dp[..., 0], dp[..., 1],
                           ddp[..., 0], ddp[..., 1], dddp[..., 0], dddp[..., 1])


def _arc_length(spline, a: float, b: float, n: int = 64) -> float:
    nodes, weights = np.polynomial.legendre.leggauss(n)
    t = 0.5 * (b - a) * nodes + 0.5 * (b + a)
    return float(0.5 * (b - a) * np.sum(weights * np.hypot(*spline(t, 1).T)))
