"""A plug-in whose law calls a plain Python helper, which numba cannot compile into it."""

import dataclasses
import math

import numba

from ddmr.control import VelocityLoop, param, register

jit_inline = numba.njit(inline="always", error_model="numpy")


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class DoesNotCompile(VelocityLoop):
    """PI on v and ω."""

    kp: float = param(20.0, unit="1/s", symbol="k_p", gt=0.0, description="proportional gain")
    ki: float = param(50.0, unit="1/s²", symbol="k_i", ge=0.0, description="integral gain")
    name = "does_not_compile"
    title = "GP"
    summary = "PI on each velocity channel through the nominal inertia"
    state = ("z_v", "z_w")


def _feed_forward(e):          # not compiled: numba cannot call it from the law
    return 0.0 * e


@jit_inline
def _law(k, s, e_v, e_w, vc_dot, wc_dot, xc, pn, u_max):
    a_v = vc_dot + _feed_forward(e_v) + k.kp * e_v + k.ki * xc[0]
    a_w = wc_dot + k.kp * e_w + k.ki * xc[1]
    u1 = pn.R * pn.M_v * a_v
    u2 = pn.R * pn.M_w * a_w / pn.L
    return 0.5 * (u1 + u2), 0.5 * (u1 - u2), (e_v, e_w), math.nan, math.nan


@jit_inline
def _init(k, e_v, e_w):
    return 0.0, 0.0


DoesNotCompile.law = _law
DoesNotCompile.init = _init
register(DoesNotCompile)
