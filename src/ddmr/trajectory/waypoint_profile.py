"""The time law of a :class:`ddmr.trajectory.waypoints.Waypoints` path: the rest-to-rest
speed profile of smooth steps along its arc length, with the turns on the spot at sharp
corners (that module's docstring says how it is planned)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .waypoint_geometry import LINE, PathPieces

#: The smooth step's peak acceleration over its mean: the profile is planned with
#: ``max_acceleration_m_s2 / SMOOTH_STEP_PEAK``.
SMOOTH_STEP_PEAK = 1.5


@dataclasses.dataclass(frozen=True)
class _Phases:
    """Phases of a rest-to-rest time law: from ``t0`` for ``dur`` seconds, the rate goes from
    ``va`` to ``vb`` (a smooth step; constant where equal), over ``ds`` from ``s0``."""

    t0: np.ndarray
    dur: np.ndarray
    s0: np.ndarray
    ds: np.ndarray
    va: np.ndarray
    vb: np.ndarray
    s_end: float


@dataclasses.dataclass(frozen=True)
class _Profile(_Phases):
    """The speed profile along the path, with a pause at each sharp corner for a turn on the
    spot: from ``turn_t0`` for ``turn_dur`` seconds the heading turns by ``turn_angle`` from
    ``turn_from``, as ``turn_phases`` (the turned angle's time law) say."""

    turn_t0: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    turn_dur: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    turn_from: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    turn_angle: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    turn_phases: tuple = ()
    turn_first: tuple = ()                 # the index of the first phase after each turn


def evaluate_phases(t0, dur, s0, va, vb, s_end, t):
    """The time law of phases at times ``t``: the distance and its first three derivatives
    (at rest before the first phase, between phases that leave a pause, after the last)."""
    j = np.clip(np.searchsorted(t0, t, side="right") - 1, 0, t0.size - 1)
    d = dur[j]
    u = np.clip((t - t0[j]) / d, 0.0, 1.0)
    a0, dv = va[j], vb[j] - va[j]
    s = s0[j] + d * (a0 * u + dv * (u ** 3 - 0.5 * u ** 4))
    v = a0 + dv * u * u * (3.0 - 2.0 * u)
    a = dv * 6.0 * u * (1.0 - u) / d
    jerk = dv * (6.0 - 12.0 * u) / d / d
    paused = (t > t0[j] + d) | (t < t0[j])                  # a pause (a turn on the spot), or not begun
    a, jerk = np.where(paused, 0.0, a), np.where(paused, 0.0, jerk)
    before, after = t < t0[0], t >= t0[-1] + dur[-1]
    still = before | after
    s = np.where(before, 0.0, np.where(after, s_end, s))
    v, a, jerk = (np.where(still, 0.0, x) for x in (v, a, jerk))
    return s, v, a, jerk


def _segment_phases(lo, hi, w_lo, w_hi, top, a):
    """(s0, s1, va, vb) of one segment ``[lo, hi]`` with speed limit ``√top``, ``v²`` at its
    ends ``w_lo, w_hi``, accelerating at most ``a`` (a ramp, a cruise, a ramp)."""
    rise_end = min(hi, lo + (top - w_lo) / (2 * a))
    fall_start = max(lo, hi - (top - w_hi) / (2 * a))
    if rise_end <= fall_start:
        knots = [(lo, w_lo), (rise_end, top), (fall_start, top), (hi, w_hi)]
    else:                                              # no cruise: up to a peak and down
        peak = min(hi, max(lo, 0.25 * (w_hi - w_lo) / a + 0.5 * (lo + hi)))
        knots = [(lo, w_lo), (peak, min(top, w_lo + 2 * a * (peak - lo))), (hi, w_hi)]
    return [(s_a, s_b, math.sqrt(max(w_a, 0.0)), math.sqrt(max(w_b, 0.0)))
            for (s_a, w_a), (s_b, w_b) in zip(knots[:-1], knots[1:]) if s_b > s_a]


def _phases(phases) -> _Phases:
    s0, s1, va, vb = (np.array(c, dtype=float) for c in zip(*phases))
    ds = s1 - s0
    dur = 2.0 * ds / (va + vb)                         # a smooth step covers the mean speed times T
    t0 = np.concatenate([[0.0], np.cumsum(dur)[:-1]])
    return _Phases(t0, dur, s0, ds, va, vb, float(s1[-1]))


def _yaw_profile(angle: float, rate: float, acceleration: float) -> _Phases:
    """Rest-to-rest turn by ``|angle|`` [rad] at most ``rate`` [rad/s], ``|ω̇| <= acceleration``."""
    return _phases(_segment_phases(0.0, abs(angle), 0.0, 0.0, rate * rate, acceleration / SMOOTH_STEP_PEAK))


def speed_profile(g: PathPieces, speed: float, a_max: float, a_lat: float, yaw_rate: float = 1.0,
             yaw_acceleration: float = 2.0) -> _Profile:
    # speed limit per piece; neighbours with the same limit merge into one segment
    limit = np.where(g.radius > 0, np.minimum(speed, np.sqrt(a_lat * g.radius)), speed)
    bounds, caps, stops, turns = [0.0], [], [True], []
    for k in range(limit.size):
        if g.s1[k] <= g.s0[k]:
            continue                                   # a leg used up by its two corners
        if caps and caps[-1] == limit[k] and not g.stop[k]:
            bounds[-1] = g.s1[k]
        else:
            stops[-1] = stops[-1] or bool(g.stop[k])
            if g.stop[k]:
                turns.append((g.s0[k], float(g.stop_turn[k]), k))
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
        phases += _segment_phases(b[i], b[i + 1], w[i], w[i + 1], cap[i] ** 2, a)
    p = _phases(phases)
    p = _Profile(p.t0, p.dur, p.s0, p.ds, p.va, p.vb, float(b[-1]))
    if not turns:
        return p
    # a pause for each turn on the spot: the phases from the stop on start later
    t0 = p.t0.copy()
    turn_t0, turn_dur, turn_from, turn_angle, yaws, firsts = [], [], [], [], [], []
    for s_stop, angle, k in turns:
        first = int(np.searchsorted(p.s0, s_stop, side="left"))     # the first phase from the stop
        yaw = _yaw_profile(angle, yaw_rate, yaw_acceleration)
        length = float(yaw.t0[-1] + yaw.dur[-1])
        start = float(t0[first])
        turn_t0.append(start)
        turn_dur.append(length)
        turn_from.append(math.atan2(g.uy[k - 1], g.ux[k - 1]) if g.kind[k - 1] == LINE else 0.0)
        turn_angle.append(angle)
        yaws.append(yaw)
        firsts.append(first)
        t0[first:] += length
    return dataclasses.replace(p, t0=t0, turn_t0=np.array(turn_t0), turn_dur=np.array(turn_dur),
                               turn_from=np.array(turn_from), turn_angle=np.array(turn_angle),
                               turn_phases=tuple(yaws), turn_first=tuple(firsts))
