"""LTV-LQR: an LQR on the unicycle's error dynamics linearised about the reference,
scheduled on the reference speed (the idea of WPILib's ``LTVUnicycleController``).

The robot-frame error ``e = (e_x, e_y, e_θ)`` of :func:`ddmr.control.backstepping.tracking_errors`
(reference minus robot), with the inputs ``δu = (v − v_r, ω − ω_r)``, linearised about the
reference moving at ``v_r``::

    ė = A e − B δu,      A = [[0, 0, 0], [0, 0, v_r], [0, 0, 0]],   B = [[1, 0], [0, 0], [0, 1]]

(``ė_x = −δv``, ``ė_y = v_r e_θ``, ``ė_θ = −δω`` to first order: the robot-minus-reference
error ``−e`` obeys ``A`` and ``+B``, the system the LQR is solved for), so ``δu = K e``
gives ``ė = (A − B K) e``. The LQR gain of ``∫ eᵀQe + δuᵀRδu``
with Bryson's weights ``Q = diag(1/q_x², 1/q_y², 1/q_θ²)``, ``R = diag(1/r_v², 1/r_ω²)``
has a closed form: the ``e_x`` channel is a scalar integrator, ``(e_y, e_θ)`` a double
integrator scaled by ``v_r``, and the continuous algebraic Riccati equation gives::

    K = [[k_x, 0, 0], [0, k_y, k_θ]],   k_x = r_v / q_x,   k_y = sgn(v_r) r_ω / q_y,
    k_θ = r_ω √(1/q_θ² + 2 |v_r| / (q_y r_ω))

    v_c = v_r + k_x e_x,        ω_c = ω_r + k_y e_y + k_θ e_θ

so the gain is scheduled on ``v_r`` exactly, at every sample, with no table
(``tests/control/test_ltv_lqr.py`` checks it against ``scipy.linalg.solve_continuous_are``
at several speeds). At ``v_r = 0`` the lateral error is not controllable (``k_y = 0``).

References
----------
WPILib ``LTVUnicycleController`` (the defaults: tolerances 0.0625 m, 0.125 m, 2 rad and
efforts 1 m/s, 2 rad/s); A. E. Bryson, Y.-C. Ho, "Applied Optimal Control", 1975 (the
weights).
"""

from __future__ import annotations

import dataclasses
import math

from .._jit import jit_inline
from .backstepping import tracking_errors
from .protocol import TrackingLaw, param, register_tracking


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class LTVLQR(TrackingLaw):
    """Bryson's tolerances and efforts of the LQR; the defaults are WPILib's."""

    x_tolerance_m: float = param(0.0625, unit="m", symbol="q_x", gt=0.0, log=True,
                                 description="along-track error weighted as 1/q_x^2")
    y_tolerance_m: float = param(0.125, unit="m", symbol="q_y", gt=0.0, log=True,
                                 description="cross-track error weighted as 1/q_y^2")
    theta_tolerance_rad: float = param(2.0, unit="rad", symbol="q_θ", gt=0.0, log=True,
                                       description="heading error weighted as 1/q_theta^2")
    v_effort_m_s: float = param(1.0, unit="m/s", symbol="r_v", gt=0.0, log=True,
                                description="linear velocity correction weighted as 1/r_v^2")
    omega_effort_rad_s: float = param(2.0, unit="rad/s", symbol="r_ω", gt=0.0, log=True,
                                      description="angular velocity correction weighted as 1/r_omega^2")
    name = "ltv_lqr"
    title = "LTV-LQR"
    summary = "LQR on the error dynamics linearised about the reference, scheduled on its speed"
    builtin = True


def lqr_gains(law: LTVLQR, v_r: float) -> tuple[float, float, float]:
    """``(k_x, k_y, k_θ)`` at the reference speed ``v_r`` [m/s] (the closed form above)."""
    return _gains(law.x_tolerance_m, law.y_tolerance_m, law.theta_tolerance_rad, law.v_effort_m_s,
                  law.omega_effort_rad_s, v_r)[:3]


@jit_inline
def _gains(qx, qy, qth, rv, rw, vr):
    """``(k_x, k_y, k_θ, dk_θ/dv_r)``."""
    sign = 1.0 if vr > 0.0 else (-1.0 if vr < 0.0 else 0.0)
    kth = rw * math.sqrt(1.0 / (qth * qth) + 2.0 * abs(vr) / (qy * rw))
    return rv / qx, sign * rw / qy, kth, sign * rw * rw / (qy * rw * kth)


@jit_inline
def _lqr_law(c, s, ref):
    ex, ey, eth = tracking_errors(s[0], s[1], s[2], ref)
    v, omega = s[3], s[4]
    vr, wr, vdr, wdr = ref[3], ref[4], ref[5], ref[6]
    kx, ky, kth, dkth = _gains(c.x_tolerance_m, c.y_tolerance_m, c.theta_tolerance_rad, c.v_effort_m_s,
                               c.omega_effort_rad_s, vr)
    vc = vr + kx * ex
    wc = wr + ky * ey + kth * eth
    exd = omega * ey - v + vr * math.cos(eth)
    eyd = -omega * ex + vr * math.sin(eth)
    ethd = wr - omega
    vcd = vdr + kx * exd
    wcd = wdr + ky * eyd + kth * ethd + dkth * vdr * eth
    # the LQR's cost-to-go eᵀPe/2 of the linearised error, P from the same Riccati solution
    # (Bᵀ P = R K: p_x = k_x / r_v², (p_yθ, p_θ) = (k_y, k_θ) / r_ω²); none at v_r = 0
    if vr != 0.0:
        p2 = ky / (c.omega_effort_rad_s ** 2)
        p3 = kth / (c.omega_effort_rad_s ** 2)
        p1 = p2 * p3 * c.omega_effort_rad_s ** 2 / vr
        lyap = 0.5 * (kx / c.v_effort_m_s ** 2 * ex * ex + p1 * ey * ey + 2.0 * p2 * ey * eth + p3 * eth * eth)
    else:
        lyap = math.nan
    return ex, ey, eth, vc, wc, vcd, wcd, lyap


LTVLQR.law = _lqr_law
register_tracking(LTVLQR)
