"""Pure pursuit: steer on the arc through a look-ahead point of the reference.

The look-ahead point (the "carrot") lies on the reference path a distance ``L_d`` of arc
ahead of the reference point, optionally scheduled on the reference speed,
``L_d = lookahead_m + lookahead_time_s · |v_r|``. ddmr's references are functions of time,
and the kernels see one reference row at a time, so the carrot is found on the
reference's osculating circle (radius ``1/κ_r``, ``κ_r = ω_r / v_r``)::

    x_c = x_r + (sin(θ_r + κ_r L_d) − sin θ_r) / κ_r
    y_c = y_r − (cos(θ_r + κ_r L_d) − cos θ_r) / κ_r          (a straight line as κ_r → 0)

which is exact on lines and circular arcs (ddmr's ``line``, ``circle`` and the legs and
arcs of ``waypoints``) and an approximation within ``L_d`` of a change of curvature (the
paper's sinusoid). With ``(d_x, d_y)`` the carrot in the robot's frame, at distance
``L = √(d_x² + d_y²)`` and bearing ``α = atan2(d_y, d_x)``, the arc through it tangent to
the heading has the curvature of the classic geometric law (Coulter 1992)::

    κ = 2 sin α / L = 2 d_y / L²
    v_c = v_r + k_x e_x,        ω_c = κ v_c

``k_x`` [1/s] corrects the along-track error, which pure pursuit, a path follower, leaves
alone (``k_x = 0`` is the textbook law; a time-parameterised reference needs it to keep
time). On a circle of radius ``ρ`` every chord from a point on it gives ``κ = 1/ρ``: a robot
on the circle stays on it, however far it lags. The commands' derivatives, for a
velocity loop's feed-forward, are those of the reference motion, ``v̇_r`` and ``ω̇_r`` (exact on
the path at constant curvature), not of the law itself.

References
----------
R. C. Coulter, "Implementation of the pure pursuit path tracking algorithm", CMU-RI-TR-92-01,
1992; MATLAB's ``controllerPurePursuit``, PythonRobotics' ``pure_pursuit`` (the speed-scheduled
look-ahead).
"""

from __future__ import annotations

import dataclasses
import math

from .._jit import jit_inline
from .._vecmath import sincos
from .backstepping import tracking_errors
from .protocol import TrackingLaw, param, register_tracking


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class PurePursuit(TrackingLaw):
    """Look-ahead and along-track gain of pure pursuit."""

    lookahead_m: float = param(0.1, unit="m", symbol="L₀", gt=0.0, log=True,
                               description="look-ahead distance along the reference (its part at rest)")
    lookahead_time_s: float = param(0.0, unit="s", symbol="t_L", ge=0.0,
                                    description="look-ahead added per m/s of reference speed (speed scheduling)")
    k_x: float = param(1.5, unit="1/s", symbol="k_x", ge=0.0,
                       description="along-track gain (0: the textbook path follower)")
    name = "pure_pursuit"
    title = "PP"
    summary = "pure pursuit: the arc through a look-ahead point of the reference (Coulter)"
    builtin = True


@jit_inline
def carrot(ref, lookahead):
    """The look-ahead point ``(x_c, y_c)`` [m] at ``lookahead`` [m] of arc ahead of the
    reference row ``ref``, on its osculating circle."""
    x, y, th, vr, wr = ref[0], ref[1], ref[2], ref[3], ref[4]
    s0, c0 = sincos(th)
    kappa = wr / vr if vr != 0.0 else 0.0
    phi = kappa * lookahead
    if abs(phi) < 1e-6:                 # a line, or an arc too gentle to tell (series to phi²)
        return x + lookahead * (c0 - 0.5 * phi * s0), y + lookahead * (s0 + 0.5 * phi * c0)
    s1, c1 = sincos(th + phi)
    return x + (s1 - s0) / kappa, y - (c1 - c0) / kappa


@jit_inline
def _pp_law(c, s, ref):
    ex, ey, eth = tracking_errors(s[0], s[1], s[2], ref)
    vr = ref[3]
    lookahead = c.lookahead_m + c.lookahead_time_s * abs(vr)
    xc, yc = carrot(ref, lookahead)
    sn, cs = sincos(s[2])
    dx = xc - s[0]
    dy = yc - s[1]
    fx = cs * dx + sn * dy                  # the carrot in the robot's frame
    fy = -sn * dx + cs * dy
    dist2 = fx * fx + fy * fy
    kappa = 2.0 * fy / dist2 if dist2 > 0.0 else 0.0
    vc = vr + c.k_x * ex
    return ex, ey, eth, vc, kappa * vc, ref[5], ref[6], math.nan


PurePursuit.law = _pp_law
register_tracking(PurePursuit)
