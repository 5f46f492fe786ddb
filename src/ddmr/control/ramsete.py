"""Ramsete: the nonlinear unicycle tracking law of De Luca, Oriolo and Vendittelli, as
WPILib ships it.

On the robot-frame error of :func:`ddmr.control.backstepping.tracking_errors`::

    k   = 2 ζ √(ω_r² + b v_r²)
    v_c = v_r cos e_θ + k e_x
    ω_c = ω_r + k e_θ + b v_r sinc(e_θ) e_y,        sinc x = sin x / x

``b > 0`` [rad²/m²] acts like a proportional gain (larger: more aggressive), ``ζ > 0``
[1/rad] like a damping ratio (larger: more damping). With perfect velocity tracking,
``V = (e_x² + e_y²)/2 + e_θ²/(2b)`` has ``V̇ = −k e_x² − (k/b) e_θ² <= 0`` (the cross
terms cancel), and the error converges for any reference that does not come to rest.
The commands' time derivatives, for a velocity loop's feed-forward, are exact (from the
error kinematics, as for KBBC).

WPILib's defaults, ``b = 2``, ``ζ = 0.7``, are tuned for FRC robots on metre-scale paths;
on the paper's path they leave 10-20 mm of error after 10 s. ddmr's default ``b = 30``
(with WPILib's ``ζ``) tracks it to under 0.25 mm with each velocity loop at 1 kHz
(docs/controllers.md): like KBBC's ``k₂ = 100``, ``b`` sets the cross-track stiffness.

References
----------
A. De Luca, G. Oriolo, M. Vendittelli, "Control of wheeled mobile robots: an experimental
overview", in RAMSETE: Articulated and Mobile Robotics for Services and Technologies,
LNCIS 270, Springer, 2001 (the law, and the book that named it); T. Veness, "Controls
Engineering in the FIRST Robotics Competition" (its derivation, as WPILib's
``RamseteController`` cites it).
"""

from __future__ import annotations

import dataclasses
import math

from .._jit import jit_inline
from .._vecmath import sincos
from .backstepping import tracking_errors
from .protocol import TrackingLaw, param, register_tracking


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class Ramsete(TrackingLaw):
    """Ramsete gains (WPILib's ζ; ``b`` for the paper's path, see the module docstring)."""

    b: float = param(30.0, unit="rad^2/m^2", symbol="b", gt=0.0, log=True,
                     description="convergence gain, like a proportional term")
    zeta: float = param(0.7, unit="1/rad", symbol="ζ", gt=0.0, log=True,
                        description="damping, like a damping ratio")
    name = "ramsete"
    title = "Ramsete"
    summary = "nonlinear unicycle law (De Luca, Oriolo, Vendittelli; WPILib's Ramsete)"
    builtin = True


@jit_inline
def sinc(x):
    """``sin x / x`` [-] and its derivative, by series near 0 (no 0/0)."""
    if abs(x) < 1e-4:
        x2 = x * x
        return 1.0 - x2 / 6.0, -x / 3.0 + x * x2 / 30.0
    s, c = sincos(x)
    return s / x, (x * c - s) / (x * x)


@jit_inline
def _ramsete_law(c, s, ref):
    ex, ey, eth = tracking_errors(s[0], s[1], s[2], ref)
    v, omega = s[3], s[4]
    vr, wr, vdr, wdr = ref[3], ref[4], ref[5], ref[6]
    se, ce = sincos(eth)
    root = math.sqrt(wr * wr + c.b * vr * vr)
    k = 2.0 * c.zeta * root
    kd = 2.0 * c.zeta * (wr * wdr + c.b * vr * vdr) / root if root > 0.0 else 0.0
    sn, snd = sinc(eth)
    vc = vr * ce + k * ex
    wc = wr + k * eth + c.b * vr * sn * ey
    exd = omega * ey - v + vr * ce
    eyd = -omega * ex + vr * se
    ethd = wr - omega
    vcd = vdr * ce - vr * se * ethd + kd * ex + k * exd
    wcd = wdr + kd * eth + k * ethd + c.b * (vdr * sn * ey + vr * snd * ethd * ey + vr * sn * eyd)
    lyap = 0.5 * (ex * ex + ey * ey) + 0.5 * eth * eth / c.b
    return ex, ey, eth, vc, wc, vcd, wcd, lyap


Ramsete.law = _ramsete_law
register_tracking(Ramsete)
