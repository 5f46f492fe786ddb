"""Armature-controlled DC motor with gearbox, one per wheel (SPEC §1.3; paper A.19-A.22).

    L_a di/dt = u − R_a i − K_b N ω_wheel,     τ_wheel = η N K_t i
"""

from .._jit import jit_inline


@jit_inline
def current_rate(u_v, current_a, wheel_speed_rad_s, c):
    """``di/dt`` [A/s] for armature voltage ``u_v`` [V] (already saturated) and wheel speed.

    ``c`` is a :class:`ddmr.model.plant.PlantConsts` (uses ``R_a, L_a, k_emf``).
    """
    return (u_v - c.R_a * current_a - c.k_emf * wheel_speed_rad_s) * (1.0 / c.L_a)


@jit_inline
def saturate(u, limit):
    """Clip ``u`` to ``[−limit, limit]`` (supply voltage or torque limit)."""
    if u > limit:
        return limit
    if u < -limit:
        return -limit
    return u
