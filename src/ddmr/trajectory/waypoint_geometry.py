"""The geometry of a :class:`ddmr.trajectory.waypoints.Waypoints` path: straight legs and the
corner blends (clothoid pairs, arcs) between them, as pieces in arc-length order (that
module's docstring says what each corner shape is)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

#: Corners that turn back by more than ``π − REVERSAL_RAD`` are sharp (the reference stops).
REVERSAL_RAD = 1e-9
#: The kinds of piece (:attr:`PathPieces.kind`).
LINE, ARC, CLOTHOID_IN, CLOTHOID_OUT = 0, 1, 2, 3


def clothoid_cut(turn_rad: float) -> float:
    """How far a symmetric clothoid pair of smallest radius 1 m that turns by ``turn_rad``
    starts before the corner's vertex [m] (scale by the radius): ``√(π|Δ|) (C(u) + S(u)
    tan(|Δ|/2))``, ``u = √(|Δ|/π)``.

    >>> round(clothoid_cut(math.pi / 2), 6)               # a right angle: 1.870096 r
    1.870096
    """
    a = abs(turn_rad)
    scale = math.sqrt(math.pi * a)
    from scipy.special import fresnel      # (imported when a path is planned: a scenario's schema needs none)
    s_u, c_u = fresnel(math.sqrt(a / math.pi))
    return scale * (float(c_u) + float(s_u) * math.tan(0.5 * a))


@dataclasses.dataclass(frozen=True)
class PathPieces:
    """The path as lines, arcs and clothoids, in arc-length order (arrays, one entry per piece)."""

    s0: np.ndarray            # arc length where the piece starts [m]
    s1: np.ndarray            # ... and ends
    kind: np.ndarray          # LINE, ARC, CLOTHOID_IN, CLOTHOID_OUT
    radius: np.ndarray        # 0 for a line; an arc's radius, a clothoid's smallest
    ax: np.ndarray            # a line's (a clothoid in's) start point and unit direction
    ay: np.ndarray
    ux: np.ndarray
    uy: np.ndarray
    cx: np.ndarray            # an arc's centre (a clothoid out's end point), start angle
    cy: np.ndarray            # (a clothoid's heading at its straight end), turning sense (+1 left)
    phi0: np.ndarray
    sign: np.ndarray
    stop: np.ndarray          # True where a sharp corner (a stop) comes before the piece
    stop_turn: np.ndarray     # ... and by how much the heading turns there [rad]
    corner_radius: np.ndarray
    last_heading: float


def path_pieces(pts: np.ndarray, radius: float, corners: str = "arc") -> PathPieces:
    d = np.diff(pts, axis=0)
    legs = np.hypot(d[:, 0], d[:, 1])
    u = d / legs[:, None]
    heading = np.arctan2(u[:, 1], u[:, 0])
    n = pts.shape[0]
    turn = np.array([math.remainder(heading[k] - heading[k - 1], 2 * math.pi) for k in range(1, n - 1)])
    radii = np.zeros(n - 2)
    cut = np.zeros(n)                          # how much each corner cuts off its two legs
    for k in range(1, n - 1):
        a = abs(turn[k - 1])
        if a == 0.0 or a > math.pi - REVERSAL_RAD or corners == "turn_in_place":
            continue                           # straight on (no blend), a reversal or turn in place (sharp)
        per_radius = clothoid_cut(a) if corners == "clothoid" else math.tan(0.5 * a)
        r = min(radius, 0.5 * min(legs[k - 1], legs[k]) / per_radius)
        radii[k - 1] = r
        cut[k] = r * per_radius
    rows = []      # (stop, stop_turn, kind, length, radius, ax, ay, ux, uy, cx, cy, phi0, sign)
    stop, stop_turn = False, 0.0
    for i in range(n - 1):
        start = pts[i] + cut[i] * u[i]
        length = max(0.0, legs[i] - cut[i] - cut[i + 1])
        rows.append((stop, stop_turn, LINE, length, 0.0, start[0], start[1], u[i, 0], u[i, 1], 0.0, 0.0, 0.0, 0.0))
        if i == n - 2:
            break
        r, sign = radii[i], math.copysign(1.0, turn[i])
        if r > 0 and corners == "arc":
            a0 = pts[i + 1] - cut[i + 1] * u[i]                   # where the arc leaves the leg
            centre = a0 + sign * r * np.array([-u[i, 1], u[i, 0]])
            phi0 = math.atan2(a0[1] - centre[1], a0[0] - centre[0])
            rows.append((False, 0.0, ARC, r * abs(turn[i]), r, 0.0, 0.0, 0.0, 0.0, centre[0], centre[1], phi0, sign))
        elif r > 0:                        # two clothoids of r |Δ| each, turning |Δ|/2 each
            a0 = pts[i + 1] - cut[i + 1] * u[i]
            a1 = pts[i + 1] + cut[i + 1] * u[i + 1]
            half = r * abs(turn[i])
            rows.append((False, 0.0, CLOTHOID_IN, half, r, a0[0], a0[1], 0.0, 0.0, 0.0, 0.0, heading[i], sign))
            rows.append((False, 0.0, CLOTHOID_OUT, half, r, 0.0, 0.0, 0.0, 0.0, a1[0], a1[1], heading[i + 1], sign))
        stop = r == 0 and turn[i] != 0.0
        stop_turn = float(turn[i]) if stop else 0.0
    table = np.array(rows, dtype=float)
    s1 = np.cumsum(table[:, 3])
    s0 = np.concatenate([[0.0], s1[:-1]])       # exactly the previous piece's end
    return PathPieces(s0, s1, table[:, 2].astype(int), *table[:, 4:].T, stop=table[:, 0] > 0,
                   stop_turn=table[:, 1], corner_radius=radii, last_heading=float(heading[-1]))
