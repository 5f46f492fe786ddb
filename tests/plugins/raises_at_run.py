"""A plug-in whose law raises as it runs."""

import dataclasses
import math

import numba

from ddmr.control import VelocityLoop, param, register

jit_inline = numba.njit(inline="always", error_model="numpy")


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class RaisesAtRun(VelocityLoop):
    """PI on v and ω."""

    kp: float = param(20.0, unit="1/s", symbol="k_p", gt=0.0, description="proportional gain")
    ki: float = param(50.0, unit="1/s²", symbol="k_i", ge=0.0, description="integral gain")
    name = "raises_at_run"
    title = "GP"
    summary = "PI on each velocity channel through the nominal inertia"
    state = ("z_v", "z_w")


@jit_inline
def _law(k, s, e_v, e_w, vc_dot, wc_dot, xc, pn, u_max):
    if e_v == e_v:
        raise ZeroDivisionError("the law gave up")
    a_v = vc_dot + k.kp * e_v + k.ki * xc[0]
    a_w = wc_dot + k.kp * e_w + k.ki * xc[1]
    u1 = pn.R * pn.M_v * a_v
    u2 = pn.R * pn.M_w * a_w / pn.L
    return 0.5 * (u1 + u2), 0.5 * (u1 - u2), (e_v, e_w), math.nan, math.nan


@jit_inline
def _init(k, e_v, e_w):
    return 0.0, 0.0


RaisesAtRun.law = _law
RaisesAtRun.init = _init
register(RaisesAtRun)
