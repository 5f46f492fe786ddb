"""Kinematic backstepping tracking law (KBBC).

Kanayama's law (paper Eqs 20-25, SPEC §3.1) turns the pose error into velocity commands::

    e_x =  cos θ (x_r − x) + sin θ (y_r − y)
    e_y = −sin θ (x_r − x) + cos θ (y_r − y)
    e_θ =  wrap(θ_r − θ)
    v_c = v_r cos e_θ + k1 e_x
    ω_c = ω_r + k2 v_r e_y + k3 v_r sin e_θ

With perfect velocity tracking, ``V = (e_x² + e_y²)/2 + (1 − cos e_θ)/k2`` has
``V̇ = −k1 e_x² − (k3/k2) v_r sin² e_θ <= 0``.

References
----------
Y. Kanayama, Y. Kimura, F. Miyazaki, T. Noguchi, "A stable tracking control method for
an autonomous mobile robot", Proc. IEEE ICRA, 1990, pp. 384-389.
"""

from __future__ import annotations

import dataclasses
import math

from .._jit import jit_inline
from .._vecmath import sincos
from .protocol import TrackingLaw, param, register_tracking


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class Backstepping(TrackingLaw):
    """Gains of the kinematic law (KBBC). Defaults are the paper's (Table A2)."""

    k1: float = param(1.5, unit="1/s", symbol="k₁", gt=0.0, log=True, description="along-track gain")
    k2: float = param(100.0, unit="1/m^2", symbol="k₂", gt=0.0, log=True, description="cross-track gain")
    k3: float = param(25.0, unit="1/m", symbol="k₃", gt=0.0, log=True, description="heading gain")
    name = "kbbc"
    title = "KBBC"
    summary = "kinematic backstepping (Kanayama), the paper's law"
    section = "kinematic"
    builtin = True


@jit_inline
def wrap_angle(a):
    """Wrap an angle [rad] into (−π, π]; angles already in range come back unchanged."""
    if -math.pi < a <= math.pi:
        return a
    r = a - 2.0 * math.pi * math.floor(a / (2.0 * math.pi) + 0.5)
    if r <= -math.pi:
        r += 2.0 * math.pi
    elif r > math.pi:
        r -= 2.0 * math.pi
    return r


@jit_inline
def tracking_errors(x, y, theta, ref):
    """``(e_x, e_y, e_θ)`` of the pose ``(x, y, θ)`` against the reference ``ref``
    (``x_r, y_r, θ_r, …``): the position error in the robot frame and the wrapped heading
    error (paper Eq 20, SPEC §3.1)."""
    dx = ref[0] - x
    dy = ref[1] - y
    s, c = sincos(theta)
    return c * dx + s * dy, -s * dx + c * dy, wrap_angle(ref[2] - theta)


@jit_inline
def backstepping(x, y, theta, v, omega, ref, k1, k2, k3):
    """Errors, commands and their time derivatives.

    ``ref`` holds ``(x_r, y_r, θ_r, v_r, ω_r, v̇_r, ω̇_r)``; ``v, omega`` are the measured
    body velocities, used for the exact derivatives ``v̇_c, ω̇_c`` of the commands (from
    the error kinematics ``ė_x = ω e_y − v + v_r cos e_θ``, ``ė_y = −ω e_x + v_r sin e_θ``,
    ``ė_θ = ω_r − ω``).

    Returns ``(e_x, e_y, e_θ, v_c, ω_c, v̇_c, ω̇_c, V)``.
    """
    ex, ey, eth = tracking_errors(x, y, theta, ref)
    vr, wr, vdr, wdr = ref[3], ref[4], ref[5], ref[6]
    se, ce = sincos(eth)
    vc = vr * ce + k1 * ex
    wc = wr + k2 * vr * ey + k3 * vr * se
    exd = omega * ey - v + vr * ce
    eyd = -omega * ex + vr * se
    ethd = wr - omega
    vcd = vdr * ce - vr * se * ethd + k1 * exd
    wcd = wdr + k2 * (vdr * ey + vr * eyd) + k3 * (vdr * se + vr * ce * ethd)
    lyap = 0.5 * (ex * ex + ey * ey) + (1.0 - ce) / k2
    return ex, ey, eth, vc, wc, vcd, wcd, lyap


@jit_inline
def _kbbc_law(c, s, ref):
    return backstepping(s[0], s[1], s[2], s[3], s[4], ref, c.k1, c.k2, c.k3)


Backstepping.law = _kbbc_law
register_tracking(Backstepping)
