"""Kinematics of a differential-drive robot (SPEC §1.1; paper Eqs 9-10 and A.13).

Point C is the midpoint of the driven axle; no lateral slip, pure rolling.
"""

from .._jit import jit_inline
from .._vecmath import sincos


@jit_inline
def wheel_speeds(v, omega, wheel_radius_m, half_track_m):
    """Wheel angular speeds ``(ω_R, ω_L)`` [rad/s] from body velocities ``v`` [m/s], ``ω`` [rad/s].

    ``ω_R = (v + L ω)/R``, ``ω_L = (v − L ω)/R``.

    >>> wheel_speeds(1.0, 0.0, 0.1, 0.275)
    (10.0, 10.0)
    """
    inv_r = 1.0 / wheel_radius_m      # one division, shared by both (and hoisted by LLVM)
    return (v + half_track_m * omega) * inv_r, (v - half_track_m * omega) * inv_r


@jit_inline
def body_velocities(omega_r, omega_l, wheel_radius_m, half_track_m):
    """Body velocities ``(v, ω)`` from wheel speeds [rad/s] (inverse of :func:`wheel_speeds`).

    >>> body_velocities(10.0, -10.0, 0.1, 0.5)
    (0.0, 2.0)
    """
    return (0.5 * wheel_radius_m * (omega_r + omega_l),
            0.5 * wheel_radius_m * (omega_r - omega_l) / half_track_m)


@jit_inline
def pose_rates(theta, v, omega):
    """``(ẋ, ẏ, θ̇) = (v cos θ, v sin θ, ω)`` in the world frame (vectorisable trig)."""
    s, c = sincos(theta)
    return v * c, v * s, omega
