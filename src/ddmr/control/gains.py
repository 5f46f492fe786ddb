"""Named gain sets: the paper's (Table A2) and ours, tuned to work at a 1 kHz sample rate."""

from __future__ import annotations

from .backstepping import Backstepping
from .pid import PIDGains, PIDVelocity
from .sliding_mode import SlidingModeVelocity
from .tracking import TrackingController

GAIN_SETS = ("paper", "tuned")
LOOPS = ("pid", "smc")


def make_controller(loop: str, gains: str = "paper") -> TrackingController:
    """The KBBC + ``loop`` controller with a named gain set.

    ``"paper"``: Table A2 (``k1..k3 = 1.5, 100, 25``; PID 95/65/2.55; SMC α = 300,
    Γ = 55), with our defaults for what the paper leaves open.
    ``"tuned"``: the same structure, retuned for a 1 kHz sampled loop that tracks without
    chattering against the supply limit, also with a 4096-count encoder or one sample of
    delay: PID ``K_p, K_i, K_d = 20, 65, 0.05`` (the paper's ``K_d = 2.55`` makes the
    sampled ω loop unstable, SPEC §4, and ``K_p = 95`` leaves no margin for an encoder);
    SMC ``α = 100`` with a boundary layer ``φ = 1`` (``sat(σ/φ)`` instead of ``sgn σ``; the
    paper's Γ = 55 at the torque level switches by 4.7 N m, 2.5 times the stall torque).
    See ``docs/gains.md``.

    >>> make_controller("smc").velocity.alpha_v
    300.0
    """
    if loop not in LOOPS:
        raise ValueError(f"unknown controller {loop!r}; expected one of {LOOPS}.")
    if gains not in GAIN_SETS:
        raise ValueError(f"unknown gain set {gains!r}; expected one of {GAIN_SETS}.")
    if gains == "paper":
        velocity = PIDVelocity() if loop == "pid" else SlidingModeVelocity()
        return TrackingController(kinematic=Backstepping(), velocity=velocity)
    if loop == "pid":
        tuned = PIDGains(kp=20.0, ki=65.0, kd=0.05)
        velocity = PIDVelocity(linear=tuned, angular=tuned)
    else:
        velocity = SlidingModeVelocity(alpha_v=100.0, alpha_w=100.0,
                                       boundary_layer_v=1.0, boundary_layer_w=1.0)
    return TrackingController(kinematic=Backstepping(), velocity=velocity)
