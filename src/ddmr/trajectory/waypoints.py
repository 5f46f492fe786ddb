"""A path through user-given waypoints that starts and stops at rest.

Geometry ("line-arc-line", as robot path planners draw corridors): straight legs between
the waypoints, each corner rounded by a circular arc of radius ``corner_radius_m``
tangent to both legs, so the heading is continuous. A corner of turn angle ``Δ`` cuts
``r tan(|Δ|/2)`` off each leg; the radius is clipped, per corner, so that the arc fits
within half of each adjacent leg, ``r <= min(L_in, L_out) / (2 tan(|Δ|/2))``, and two
corners never overlap. With radius 0 (or a reversal, ``|Δ| = π``) a corner is sharp and
the reference stops there: a heading that jumps needs zero speed.

Time law: a rest-to-rest speed profile along the arc length ``s``. The speed ``v(s)`` is
the largest that keeps ``v <= speed_m_s`` on the legs, ``v <= min(speed_m_s, √(a_lat r))``
on an arc of radius ``r`` (lateral acceleration ``v²/r <= a_lat``), 0 at the ends and at
sharp corners, and changes speed only through *smooth steps*: each change from ``v_a`` to
``v_b`` takes ``T = 1.5 |v_b − v_a| / a_max`` with

    v(t) = v_a + (v_b − v_a) (3u² − 2u³),   u = (t − t_0) / T,

whose acceleration ``6 (v_b − v_a) u (1 − u) / T`` is continuous, zero at both ends and
at most ``a_max``. A smooth step covers the distance of a constant-acceleration ramp of
the same duration, so the profile is planned as the classic one with ``2/3 a_max``
(forward and backward passes over the speed limits) and each ramp is then replaced by a
smooth step; a ramp is split where the speed limit changes, so that the smooth step never
exceeds a limit on the way.

What is continuous: the position, the heading (``θ_r``), ``v_r`` and ``v̇_r``
everywhere. The curvature jumps from 0 to ``±1/r`` where a leg meets an arc, so there
``ω_r = κ v_r`` steps by ``v_r / r`` and ``ω̇_r = κ v̇_r`` steps too (a clothoid would
avoid that; a tangent-continuous line-arc path is what corridors are usually drawn with).

At rest (the start, sharp corners, and from the end on) the heading is the path's
tangent (:meth:`Waypoints.path_tangent`): the first leg's direction before the start,
the last leg's after the end, the next leg's at a sharp corner. The reference stays at
the last waypoint from :attr:`Waypoints.end_time_s` on.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .base import FlatOutputs, Trajectory

#: Corners that turn back by more than ``π − REVERSAL_RAD`` are sharp (the reference stops).
REVERSAL_RAD = 1e-9
#: The smooth step's peak acceleration over its mean: the profile is planned with
#: ``max_acceleration_m_s2 / SMOOTH_STEP_PEAK``.
SMOOTH_STEP_PEAK = 1.5


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class Waypoints(Trajectory):
    """Straight legs through ``points_m`` joined by arcs, from rest to rest at the last point.

    Parameters
    ----------
    points_m : array (n, 2)
        Waypoints [m], n >= 2, consecutive points distinct.
    speed_m_s : float
        Cruise speed [m/s], > 0: the speed on the legs, never exceeded.
    corner_radius_m : float
        Radius of the arc that rounds each corner [m], >= 0, clipped per corner so that the
        arc fits within half of each adjacent leg; 0: sharp corners, where the reference
        stops (and a heading that jumps there).
    max_acceleration_m_s2 : float
        Largest ``|v̇_r|`` [m/s²], > 0.
    max_lateral_acceleration_m_s2 : float
        On an arc of radius ``r`` the speed is at most ``√(a_lat r)`` [m/s²], > 0.

    Two Waypoints are equal when their points and parameters are.

    Examples
    --------
    >>> w = Waypoints(points_m=[(0, 0), (4, 0), (4, 4)], speed_m_s=0.5)
    >>> round(w.end_time_s, 4), round(w.length_m, 4)         # 0.25 m corner arc
    (17.7394, 7.8927)
    >>> w.sample(100.0)[:4].round(12).tolist()                # at rest at (4, 4), heading +y
    [4.0, 4.0, 1.570796326795, 0.0]
    """

    points_m: np.ndarray
    speed_m_s: float = 0.5
    corner_radius_m: float = 0.25
    max_acceleration_m_s2: float = 0.5
    max_lateral_acceleration_m_s2: float = 0.5

    def __post_init__(self) -> None:
        pts = np.array(self.points_m, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError(f"`points_m` must have shape (n, 2), got shape {pts.shape}.")
        if pts.shape[0] < 2:
            raise ValueError(f"`points_m` needs at least 2 waypoints, got {pts.shape[0]}.")
        if not np.all(np.isfinite(pts)):
            raise ValueError("`points_m` must be finite.")
        seg = np.hypot(*np.diff(pts, axis=0).T)
        if np.any(seg <= 0):
            raise ValueError(f"`points_m`: waypoint {int(np.argmin(seg)) + 1} repeats the one before it.")
        if not np.all(np.isfinite(seg)):
            raise ValueError(f"`points_m`: waypoints {int(np.argmax(seg))} and {int(np.argmax(seg)) + 1} are "
                             "too far apart for a float distance.")
        for name, low in (("speed_m_s", "> 0 [m/s]"), ("max_acceleration_m_s2", "> 0 [m/s^2]"),
                          ("max_lateral_acceleration_m_s2", "> 0 [m/s^2]")):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"`{name}` must be finite and {low}, got {value!r}.")
        r = self.corner_radius_m
        if not (math.isfinite(r) and r >= 0):
            raise ValueError(f"`corner_radius_m` must be finite and >= 0 [m] (0: sharp corners), got {r!r}.")
        pts.setflags(write=False)
        object.__setattr__(self, "points_m", pts)
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):    # checked below
            geometry = _geometry(pts, float(r))
            profile = _profile(geometry, self.speed_m_s, self.max_acceleration_m_s2,
                               self.max_lateral_acceleration_m_s2)
        object.__setattr__(self, "_pieces", geometry)
        object.__setattr__(self, "_profile", profile)
        if not (math.isfinite(self.end_time_s) and np.all(np.isfinite(profile.dur))):
            raise ValueError(f"`speed_m_s` = {self.speed_m_s!r}, `max_acceleration_m_s2` = "
                             f"{self.max_acceleration_m_s2!r}, `max_lateral_acceleration_m_s2` = "
                             f"{self.max_lateral_acceleration_m_s2!r}: the path's duration is not a finite "
                             "number of seconds.")

    def _key(self) -> tuple:
        return (tuple(self.points_m.ravel().tolist()), self.points_m.shape, self.speed_m_s,
                self.corner_radius_m, self.max_acceleration_m_s2, self.max_lateral_acceleration_m_s2)

    def __eq__(self, other):
        if type(other) is not type(self):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def __setstate__(self, state):
        self.__dict__.update(state)
        self.points_m.setflags(write=False)     # an unpickled copy is read-only too

    # ------------------------------------------------------------------ properties

    @property
    def end_time_s(self) -> float:
        """When the reference arrives, at rest, at the last waypoint [s]."""
        return float(self._profile.t0[-1] + self._profile.dur[-1])

    @property
    def duration_s(self) -> float:
        """The same as :attr:`end_time_s` [s]."""
        return self.end_time_s

    @property
    def length_m(self) -> float:
        """Arc length of the path, legs and corner arcs [m]."""
        return float(self._pieces.s1[-1])

    @property
    def corner_radii_m(self) -> np.ndarray:
        """Radius of each corner's arc after clipping [m], ``(n − 2,)``; 0 where sharp."""
        return self._pieces.corner_radius.copy()

    # ------------------------------------------------------------------ the reference

    def arc_length(self, t_s) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``s`` [m] and its time derivatives ``v, v̇, v̈`` at times ``t_s`` [s]."""
        t = np.asarray(t_s, dtype=float)
        p = self._profile
        j = np.clip(np.searchsorted(p.t0, t, side="right") - 1, 0, p.t0.size - 1)
        dur = p.dur[j]
        u = np.clip((t - p.t0[j]) / dur, 0.0, 1.0)
        va, dv = p.va[j], p.vb[j] - p.va[j]
        s = p.s0[j] + dur * (va * u + dv * (u ** 3 - 0.5 * u ** 4))
        v = va + dv * u * u * (3.0 - 2.0 * u)
        a = dv * 6.0 * u * (1.0 - u) / dur
        jerk = dv * (6.0 - 12.0 * u) / dur / dur
        before, after = t < p.t0[0], t >= p.t0[-1] + p.dur[-1]
        still = before | after
        s = np.where(before, 0.0, np.where(after, p.s_end, s))
        v, a, jerk = (np.where(still, 0.0, x) for x in (v, a, jerk))
        return s, v, a, jerk

    def _frame(self, s):
        """Position, unit tangent, signed curvature at arc lengths ``s`` (the piece that
        starts at ``s`` where two meet)."""
        g = self._pieces
        k = np.clip(np.searchsorted(g.s0, s, side="right") - 1, 0, g.s0.size - 1)
        ds = s - g.s0[k]
        arc = g.radius[k] > 0
        rad = np.where(arc, g.radius[k], 1.0)
        phi = g.phi0[k] + g.sign[k] * ds / rad
        cphi, sphi = np.cos(phi), np.sin(phi)
        x = np.where(arc, g.cx[k] + rad * cphi, g.ax[k] + g.ux[k] * ds)
        y = np.where(arc, g.cy[k] + rad * sphi, g.ay[k] + g.uy[k] * ds)
        tx = np.where(arc, -g.sign[k] * sphi, g.ux[k])
        ty = np.where(arc, g.sign[k] * cphi, g.uy[k])
        kappa = np.where(arc, g.sign[k] / rad, 0.0)
        # the ends exactly: the reference rests on the first and the last waypoint
        first, last = s <= 0.0, s >= g.s1[-1]
        x = np.where(first, self.points_m[0, 0], np.where(last, self.points_m[-1, 0], x))
        y = np.where(first, self.points_m[0, 1], np.where(last, self.points_m[-1, 1], y))
        return x, y, tx, ty, kappa

    def flat_outputs(self, t_s):
        s, v, a, jerk = self.arc_length(t_s)
        x, y, tx, ty, k = self._frame(s)
        nx, ny = -ty, tx
        # ṗ = v t̂;  p̈ = v̇ t̂ + κ v² n̂;  p⃛ = (v̈ − κ² v³) t̂ + 3 κ v v̇ n̂  (κ constant on a piece)
        c2, c3t, c3n = k * v * v, jerk - k * k * v ** 3, 3.0 * k * v * a
        return FlatOutputs(x, y, v * tx, v * ty, a * tx + c2 * nx, a * ty + c2 * ny,
                           c3t * tx + c3n * nx, c3t * ty + c3n * ny)

    def path_tangent(self, t_s):
        """Heading [rad] and curvature [1/m] of the path at the reference point: the first
        leg's before the start, the last leg's after the end, the next leg's at a sharp corner."""
        s, *_ = self.arc_length(t_s)
        g = self._pieces
        _, _, tx, ty, kappa = self._frame(s)
        heading = np.arctan2(ty, tx)
        end = s >= g.s1[-1]
        heading = np.where(end, g.last_heading, heading)
        return heading, np.where(end, 0.0, kappa)


# ---------------------------------------------------------------------- geometry

@dataclasses.dataclass(frozen=True)
class _Pieces:
    """The path as lines and arcs, in arc-length order (arrays, one entry per piece)."""

    s0: np.ndarray            # arc length where the piece starts [m]
    s1: np.ndarray            # ... and ends
    radius: np.ndarray        # 0 for a line
    ax: np.ndarray            # a line's start point and unit direction
    ay: np.ndarray
    ux: np.ndarray
    uy: np.ndarray
    cx: np.ndarray            # an arc's centre, start angle, turning sense (+1 left)
    cy: np.ndarray
    phi0: np.ndarray
    sign: np.ndarray
    stop: np.ndarray          # True where a sharp corner (a stop) comes before the piece
    corner_radius: np.ndarray
    last_heading: float


def _geometry(pts: np.ndarray, radius: float) -> _Pieces:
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
        if a == 0.0 or a > math.pi - REVERSAL_RAD:
            continue                           # straight on (no arc) or a reversal (sharp)
        half = math.tan(0.5 * a)
        r = min(radius, 0.5 * min(legs[k - 1], legs[k]) / half)
        radii[k - 1] = r
        cut[k] = r * half
    rows = []                                  # (stop, length, radius, ax, ay, ux, uy, cx, cy, phi0, sign)
    stop = False
    for i in range(n - 1):
        start = pts[i] + cut[i] * u[i]
        length = max(0.0, legs[i] - cut[i] - cut[i + 1])
        rows.append((stop, length, 0.0, start[0], start[1], u[i, 0], u[i, 1], 0.0, 0.0, 0.0, 0.0))
        if i == n - 2:
            break
        r, sign = radii[i], math.copysign(1.0, turn[i])
        if r > 0:
            a0 = pts[i + 1] - cut[i + 1] * u[i]                   # where the arc leaves the leg
            centre = a0 + sign * r * np.array([-u[i, 1], u[i, 0]])
            phi0 = math.atan2(a0[1] - centre[1], a0[0] - centre[0])
            length = r * abs(turn[i])
            rows.append((False, length, r, 0.0, 0.0, 0.0, 0.0, centre[0], centre[1], phi0, sign))
        stop = r == 0 and turn[i] != 0.0
    table = np.array(rows, dtype=float)
    s1 = np.cumsum(table[:, 1])
    s0 = np.concatenate([[0.0], s1[:-1]])       # exactly the previous piece's end
    return _Pieces(s0, s1, *table[:, 2:].T, stop=table[:, 0] > 0, corner_radius=radii,
                   last_heading=float(heading[-1]))


# ---------------------------------------------------------------------- speed profile

@dataclasses.dataclass(frozen=True)
class _Profile:
    """Phases of the time law: from ``t0`` for ``dur`` seconds, the speed goes from ``va``
    to ``vb`` (a smooth step; constant where equal), over ``ds`` of arc length from ``s0``."""

    t0: np.ndarray
    dur: np.ndarray
    s0: np.ndarray
    ds: np.ndarray
    va: np.ndarray
    vb: np.ndarray
    s_end: float


def _profile(g: _Pieces, speed: float, a_max: float, a_lat: float) -> _Profile:
    # speed limit per piece; neighbours with the same limit merge into one segment
    limit = np.where(g.radius > 0, np.minimum(speed, np.sqrt(a_lat * g.radius)), speed)
    bounds, caps, stops = [0.0], [], [True]
    for k in range(limit.size):
        if g.s1[k] <= g.s0[k]:
            continue                                   # a leg used up by its two corners
        if caps and caps[-1] == limit[k] and not g.stop[k]:
            bounds[-1] = g.s1[k]
        else:
            stops[-1] = stops[-1] or bool(g.stop[k])
            bounds.append(g.s1[k])
            caps.append(limit[k])
            stops.append(False)
    stops[-1] = True
    b, cap = np.array(bounds), np.array(caps)
    # v² at the nodes: at most each adjacent segment's limit, 0 at the ends and sharp corners
    w = np.minimum(np.concatenate([[0.0], cap ** 2]), np.concatenate([cap ** 2, [0.0]]))
    w[np.array(stops)] = 0.0
    a = a_max / SMOOTH_STEP_PEAK
    for i in range(cap.size):                          # forward: accelerate at most a
        w[i + 1] = min(w[i + 1], w[i] + 2 * a * (b[i + 1] - b[i]))
    for i in range(cap.size - 1, -1, -1):              # backward: decelerate at most a
        w[i] = min(w[i], w[i + 1] + 2 * a * (b[i + 1] - b[i]))
    phases = []                                        # (s0, s1, va, vb)
    for i in range(cap.size):
        lo, hi, top = b[i], b[i + 1], cap[i] ** 2
        rise_end = min(hi, lo + (top - w[i]) / (2 * a))
        fall_start = max(lo, hi - (top - w[i + 1]) / (2 * a))
        if rise_end <= fall_start:
            knots = [(lo, w[i]), (rise_end, top), (fall_start, top), (hi, w[i + 1])]
        else:                                          # no cruise: up to a peak and down
            peak = min(hi, max(lo, 0.25 * (w[i + 1] - w[i]) / a + 0.5 * (lo + hi)))
            knots = [(lo, w[i]), (peak, min(top, w[i] + 2 * a * (peak - lo))), (hi, w[i + 1])]
        for (s_a, w_a), (s_b, w_b) in zip(knots[:-1], knots[1:]):
            if s_b > s_a:
                phases.append((s_a, s_b, math.sqrt(max(w_a, 0.0)), math.sqrt(max(w_b, 0.0))))
    s0, s1, va, vb = (np.array(c, dtype=float) for c in zip(*phases))
    ds = s1 - s0
    dur = 2.0 * ds / (va + vb)                         # a smooth step covers the mean speed times T
    t0 = np.concatenate([[0.0], np.cumsum(dur)[:-1]])
    return _Profile(t0, dur, s0, ds, va, vb, float(b[-1]))
