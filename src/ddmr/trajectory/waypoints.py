"""A path through user-given waypoints that starts and stops at rest.

Geometry: straight legs between the waypoints, each corner blended by one of three shapes
(``corners``):

- ``"clothoid"`` (the default): a symmetric pair of clothoids (Euler spirals), the
  curvature linear in arc length from 0 to ``±1/r`` at the corner's middle and back to 0,
  ``r = corner_radius_m`` its smallest radius. The curvature is continuous, so
  ``ω_r = κ v_r`` is too (no yaw-rate steps where a leg meets the blend). Each half turns
  ``|Δ|/2`` over ``L_c = r |Δ|``; the blend cuts ``D = r √(π|Δ|) (C(u) + S(u) tan(|Δ|/2))``,
  ``u = √(|Δ|/π)`` (Fresnel integrals ``C, S``), off each leg.
- ``"arc"``: a circular arc of radius ``r`` tangent to both legs (line-arc-line, as
  corridors are usually drawn); it cuts ``r tan(|Δ|/2)`` off each leg. The heading is
  continuous but the curvature jumps from 0 to ``±1/r``, so ``ω_r`` steps by ``v_r / r``
  there.
- ``"turn_in_place"``: no blend; the reference stops at every corner and turns on the spot.

A blend's radius is clipped, per corner, so that it fits within half of each adjacent leg
(two blends never overlap). With radius 0, or a reversal (``|Δ| = π``, which no blend
fits), a corner is *sharp*: the reference stops there, turns on the spot at most
``max_yaw_rate_rad_s`` (a rest-to-rest yaw profile of smooth steps, ``|ω̇_r| <=
max_yaw_acceleration_rad_s2``, the heading continuous), and goes on. The heading never
jumps.

Time law: a rest-to-rest speed profile along the arc length ``s``. The speed ``v(s)`` is
the largest that keeps ``v <= speed_m_s`` on the legs, ``v <= min(speed_m_s, √(a_lat r))``
on a blend of smallest radius ``r`` (lateral acceleration ``v² |κ| <= a_lat``), 0 at the
ends and at sharp corners, and changes speed only through *smooth steps*: each change from
``v_a`` to ``v_b`` takes ``T = 1.5 |v_b − v_a| / a_max`` with

    v(t) = v_a + (v_b − v_a) (3u² − 2u³),   u = (t − t_0) / T,

whose acceleration ``6 (v_b − v_a) u (1 − u) / T`` is continuous, zero at both ends and
at most ``a_max``. A smooth step covers the distance of a constant-acceleration ramp of
the same duration, so the profile is planned as the classic one with ``2/3 a_max``
(forward and backward passes over the speed limits) and each ramp is then replaced by a
smooth step; a ramp is split where the speed limit changes, so that the smooth step never
exceeds a limit on the way. A turn on the spot is the same profile in the heading.

Where the legs are too short to reach ``speed_m_s``, :attr:`Waypoints.peak_speed_m_s`
says the largest speed reached (the scenario checks warn about it).

What is continuous: the position, the heading (``θ_r``), ``v_r`` and ``v̇_r`` everywhere;
with clothoids also ``ω_r`` (``ω̇_r = κ' v_r² + κ v̇_r`` steps where ``κ'`` does); on a
turn on the spot ``ω_r`` and ``ω̇_r``.

At rest (the start, sharp corners, and from the end on) the heading is the path's
tangent (:meth:`Waypoints.path_tangent`): the first leg's direction before the start,
the last leg's after the end, and during a turn on the spot the turning heading. The
reference stays at the last waypoint from :attr:`Waypoints.end_time_s` on.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .._params import check_params, param
from .base import FlatOutputs, Trajectory
from .waypoint_csv import X_NAMES, Y_NAMES, parse_waypoint_csv  # noqa: F401  (re-exported)
from .waypoint_geometry import REVERSAL_RAD, clothoid_cut  # noqa: F401  (re-exported)
from .waypoint_geometry import ARC, CLOTHOID_IN, CLOTHOID_OUT, path_pieces
from .waypoint_profile import SMOOTH_STEP_PEAK  # noqa: F401  (re-exported)
from .waypoint_profile import evaluate_phases, speed_profile

#: The corner shapes (module docstring).
CORNERS = ("clothoid", "arc", "turn_in_place")


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class Waypoints(Trajectory):
    """Straight legs through ``points_m`` joined by blended corners, from rest to rest at
    the last point.

    Parameters
    ----------
    points_m : array (n, 2)
        Waypoints [m], n >= 2, consecutive points distinct.
    speed_m_s : float
        Cruise speed [m/s], > 0: the speed on the legs, never exceeded.
    corner_radius_m : float
        Smallest radius of each corner's blend [m], >= 0 (the arc's radius for ``corners =
        "arc"``), clipped per corner so that the blend fits within half of each adjacent
        leg; 0: sharp corners, where the reference stops and turns on the spot.
    max_acceleration_m_s2 : float
        Largest ``|v̇_r|`` [m/s²], > 0.
    max_lateral_acceleration_m_s2 : float
        On a blend of smallest radius ``r`` the speed is at most ``√(a_lat r)`` [m/s²], > 0.
    corners : str
        ``"clothoid"`` (default; curvature-continuous), ``"arc"`` or ``"turn_in_place"``
        (module docstring).
    max_yaw_rate_rad_s : float
        Largest ``|ω_r|`` of a turn on the spot [rad/s], > 0.
    max_yaw_acceleration_rad_s2 : float
        Largest ``|ω̇_r|`` of a turn on the spot [rad/s²], > 0.

    Two Waypoints are equal when their points and parameters are.

    Examples
    --------
    >>> w = Waypoints(points_m=[(0, 0), (4, 0), (4, 4)], speed_m_s=0.5, corners="arc")
    >>> round(w.end_time_s, 4), round(w.length_m, 4)         # 0.25 m corner arc
    (17.7394, 7.8927)
    >>> w.sample(100.0)[:4].round(12).tolist()                # at rest at (4, 4), heading +y
    [4.0, 4.0, 1.570796326795, 0.0]
    """

    points_m: np.ndarray
    speed_m_s: float = param(0.5, unit="m/s", gt=0, description="cruise speed on the legs, never exceeded")
    corner_radius_m: float = param(0.25, unit="m", ge=0, description=(
        "smallest radius of a corner's blend (the arc's radius for corners = \"arc\"), clipped per corner so "
        "that the blend fits within half of each adjacent leg; 0: sharp corners, where the reference stops and "
        "turns on the spot"))
    corners: str = param("clothoid", choices=CORNERS, description=(
        "how corners are blended: clothoid (curvature 0 to 1/corner_radius_m and back, linear in arc length: "
        "omega_r continuous), arc (a circular arc: omega_r steps where it meets a leg; the corners of earlier "
        "ddmr versions), turn_in_place (stop at each corner and turn on the spot); a reversal (U-turn) always "
        "turns on the spot"))
    max_yaw_rate_rad_s: float = param(1.0, unit="rad/s", gt=0, description="largest |omega_r| of a turn on the spot")
    max_yaw_acceleration_rad_s2: float = param(2.0, unit="rad/s^2", gt=0, description=(
        "largest |d omega_r/dt| of a turn on the spot, which stays continuous"))
    max_acceleration_m_s2: float = param(0.5, unit="m/s^2", gt=0, description=(
        "largest magnitude of dv_r/dt, which stays continuous (smooth speed changes from rest to rest)"))
    max_lateral_acceleration_m_s2: float = param(0.5, unit="m/s^2", gt=0, description=(
        "on a blend of smallest radius r the speed is at most sqrt(this * r), so v_r^2 |kappa| <= this"))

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
            k = int(np.argmin(seg)) + 1
            raise ValueError(f"`points_m`: waypoint {k} repeats the one before it: ({pts[k, 0]:g}, {pts[k, 1]:g}).")
        if not np.all(np.isfinite(seg)):
            raise ValueError(f"`points_m`: waypoints {int(np.argmax(seg))} and {int(np.argmax(seg)) + 1} are "
                             "too far apart for a float distance.")
        check_params(self)
        r = self.corner_radius_m
        pts.setflags(write=False)
        object.__setattr__(self, "points_m", pts)
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):    # checked below
            geometry = path_pieces(pts, float(r), self.corners)
            profile = speed_profile(geometry, self.speed_m_s, self.max_acceleration_m_s2,
                               self.max_lateral_acceleration_m_s2, self.max_yaw_rate_rad_s,
                               self.max_yaw_acceleration_rad_s2)
        object.__setattr__(self, "_pieces", geometry)
        object.__setattr__(self, "_profile", profile)
        if not (math.isfinite(self.end_time_s) and np.all(np.isfinite(profile.dur))):
            raise ValueError(f"`speed_m_s` = {self.speed_m_s!r}, `max_acceleration_m_s2` = "
                             f"{self.max_acceleration_m_s2!r}, `max_lateral_acceleration_m_s2` = "
                             f"{self.max_lateral_acceleration_m_s2!r}: the path's duration is not a finite "
                             "number of seconds.")

    def _key(self) -> tuple:
        return (tuple(self.points_m.ravel().tolist()), self.points_m.shape, self.speed_m_s,
                self.corner_radius_m, self.max_acceleration_m_s2, self.max_lateral_acceleration_m_s2,
                self.corners, self.max_yaw_rate_rad_s, self.max_yaw_acceleration_rad_s2)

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
        """Arc length of the path, legs and corner blends [m]."""
        return float(self._pieces.s1[-1])

    @property
    def corner_radii_m(self) -> np.ndarray:
        """Smallest radius of each corner's blend after clipping [m], ``(n − 2,)``; 0 where
        sharp (or straight on)."""
        return self._pieces.corner_radius.copy()

    @property
    def peak_speed_m_s(self) -> float:
        """The largest speed the reference reaches [m/s]: ``speed_m_s`` unless no leg is long
        enough to accelerate to it."""
        return float(max(np.max(self._profile.va), np.max(self._profile.vb)))

    @property
    def turns(self) -> list[tuple[float, float, float, float]]:
        """Each turn on the spot as ``(start [s], duration [s], heading before [rad], turn
        angle [rad])``, in time order."""
        p = self._profile
        return [(float(a), float(b), float(c), float(d))
                for a, b, c, d in zip(p.turn_t0, p.turn_dur, p.turn_from, p.turn_angle)]

    # ------------------------------------------------------------------ the reference

    def arc_length(self, t_s) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``s`` [m] and its time derivatives ``v, v̇, v̈`` at times ``t_s`` [s]."""
        p = self._profile
        return evaluate_phases(p.t0, p.dur, p.s0, p.va, p.vb, p.s_end, np.asarray(t_s, dtype=float))

    def _frame(self, s):
        """Position, unit tangent, signed curvature and its arc-length derivative at arc
        lengths ``s`` (the piece that starts at ``s`` where two meet)."""
        g = self._pieces
        k = np.clip(np.searchsorted(g.s0, s, side="right") - 1, 0, g.s0.size - 1)
        ds = s - g.s0[k]
        kind = g.kind[k]
        arc = kind == ARC
        rad = np.where(g.radius[k] > 0, g.radius[k], 1.0)
        sign = g.sign[k]
        # line
        x = g.ax[k] + g.ux[k] * ds
        y = g.ay[k] + g.uy[k] * ds
        tx, ty = g.ux[k], g.uy[k]
        kappa = np.zeros_like(ds)
        dkappa = np.zeros_like(ds)
        # arc
        phi = g.phi0[k] + sign * ds / rad
        cphi, sphi = np.cos(phi), np.sin(phi)
        x = np.where(arc, g.cx[k] + rad * cphi, x)
        y = np.where(arc, g.cy[k] + rad * sphi, y)
        tx = np.where(arc, -sign * sphi, tx)
        ty = np.where(arc, sign * cphi, ty)
        kappa = np.where(arc, sign / rad, kappa)
        # clothoids: in from (ax, ay) at heading phi0; out measured back from its end (cx, cy)
        c_in, c_out = kind == CLOTHOID_IN, kind == CLOTHOID_OUT
        if np.any(c_in | c_out):
            length = g.s1[k] - g.s0[k]
            rl = rad * np.where(length > 0, length, 1.0)               # r L_c
            scale = np.sqrt(np.pi * rl)
            q = np.where(c_out, length - ds, ds)                       # distance from the straight end
            psi0 = np.where(c_out, g.phi0[k] + np.pi, g.phi0[k])       # heading leaving the straight end
            turn = np.where(c_out, -sign, sign)
            from scipy.special import fresnel  # (imported when sampled, as in waypoint_geometry)
            fs, fc = fresnel(q / scale)
            c0, s0 = np.cos(psi0), np.sin(psi0)
            px = np.where(c_out, g.cx[k], g.ax[k]) + scale * (c0 * fc - turn * s0 * fs)
            py = np.where(c_out, g.cy[k], g.ay[k]) + scale * (s0 * fc + turn * c0 * fs)
            psi = psi0 + turn * q * q / (2.0 * rl)
            back = np.where(c_out, -1.0, 1.0)                          # the out piece is walked backwards
            clo = c_in | c_out
            x, y = np.where(clo, px, x), np.where(clo, py, y)
            tx, ty = np.where(clo, back * np.cos(psi), tx), np.where(clo, back * np.sin(psi), ty)
            kappa = np.where(clo, sign * q / rl, kappa)
            dkappa = np.where(c_in, sign / rl, np.where(c_out, -sign / rl, dkappa))
        # the ends exactly: the reference rests on the first and the last waypoint
        first, last = s <= 0.0, s >= g.s1[-1]
        x = np.where(first, self.points_m[0, 0], np.where(last, self.points_m[-1, 0], x))
        y = np.where(first, self.points_m[0, 1], np.where(last, self.points_m[-1, 1], y))
        return x, y, tx, ty, kappa, dkappa

    def flat_outputs(self, t_s):
        s, v, a, jerk = self.arc_length(t_s)
        x, y, tx, ty, k, dk = self._frame(s)
        nx, ny = -ty, tx
        # ṗ = v t̂;  p̈ = v̇ t̂ + κ v² n̂;  p⃛ = (v̈ − κ² v³) t̂ + (3 κ v v̇ + κ' v³) n̂  (κ' = dκ/ds)
        c2, c3t, c3n = k * v * v, jerk - k * k * v ** 3, 3.0 * k * v * a + dk * v ** 3
        return FlatOutputs(x, y, v * tx, v * ty, a * tx + c2 * nx, a * ty + c2 * ny,
                           c3t * tx + c3n * nx, c3t * ty + c3n * ny)

    def path_tangent(self, t_s):
        """Heading [rad] and curvature [1/m] of the path at the reference point: the first
        leg's before the start, the last leg's after the end, the next leg's at a sharp corner
        (where :meth:`sample` turns the heading on the spot)."""
        s, *_ = self.arc_length(t_s)
        g = self._pieces
        _, _, tx, ty, kappa, _ = self._frame(s)
        heading = np.arctan2(ty, tx)
        end = s >= g.s1[-1]
        heading = np.where(end, g.last_heading, heading)
        return heading, np.where(end, 0.0, kappa)

    def sample(self, t_s) -> np.ndarray:
        """:meth:`Trajectory.sample`, with the turns on the spot at sharp corners: there the
        reference rests (``v_r = v̇_r = 0``) while ``θ_r`` turns with ``ω_r``, ``ω̇_r`` of a
        rest-to-rest yaw profile (:attr:`turns`)."""
        t = np.asarray(t_s, dtype=float)
        out = super().sample(t)
        p = self._profile
        for k, (t0, yaw) in enumerate(zip(p.turn_t0, p.turn_phases)):
            # at rest on the corner from the arrival to the departure (each within rounding of
            # the turn's start and end): the heading is the turn's there, not the next leg's
            first = p.turn_first[k]
            arrive, leave = p.t0[first - 1] + p.dur[first - 1], p.t0[first]
            inside = (t >= min(t0, arrive)) & (t <= max(t0 + p.turn_dur[k], leave))
            # and on the way in where the speed is already below sample()'s rest threshold
            inside |= (t >= p.t0[first - 1]) & (t < t0) & (out[..., 3] == 0.0)
            if not np.any(inside):
                continue
            sign = math.copysign(1.0, p.turn_angle[k])
            angle, rate, acc, _ = evaluate_phases(yaw.t0, yaw.dur, yaw.s0, yaw.va, yaw.vb, yaw.s_end, t[inside] - t0)
            heading = p.turn_from[k] + sign * angle
            out[inside, 2] = np.arctan2(np.sin(heading), np.cos(heading))
            out[inside, 3] = 0.0
            out[inside, 4] = sign * rate
            out[inside, 5] = 0.0
            out[inside, 6] = sign * acc
        return out
