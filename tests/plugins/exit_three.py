"""A plug-in that calls sys.exit(3) as it is imported."""

import dataclasses
import sys

sys.exit(3)
import math

import numba

from ddmr.control import VelocityLoop, param, register

jit_inline = numba.njit(inline="always", error_model="numpy")


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class ExitThree(VelocityLoop):
    """PI on v and ω."""

    kp: float = param(20.0, unit="1/s", symbol="k_p", gt=0.0, description="proportional gain")
    ki: float = param(50.0, unit="1/s²", symbol="k_i", ge=0.0, description="integral gain")
    name = "exit_three"
    title = "GP"
    summary = "PI on each velocity channel through the nominal inertia"
    state = ("z_v", "z_w")


@jit_inline
def _law(k, s, e_v, e_w, vc_dot, wc_dot, xc, pn, u_max):
    a_v = vc_dot + k.kp * e_v + k.ki * xc[0]
    a_w = wc_dot + k.kp * e_w + k.ki * xc[1]
    u1 = pn.R * pn.M_v * a_v
    u2 = pn.R * pn.M_w * a_w / pn.L
    return 0.5 * (u1 + u2), 0.5 * (u1 - u2), (e_v, e_w), math.nan, math.nan


@jit_inline
def _init(k, e_v, e_w):
    return 0.0, 0.0


ExitThree.law = _law
ExitThree.init = _init
register(ExitThree)
