"""A plug-in whose law raises as it runs, inside numba's own code (a singular matrix inverted)."""

import dataclasses
import math

import numba
import numpy as np

from ddmr.control import VelocityLoop, param, register

jit_inline = numba.njit(inline="always", error_model="numpy")


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class RaisesOnSample(VelocityLoop):
    """PI on v and ω."""

    kp: float = param(20.0, unit="1/s", symbol="k_p", gt=0.0, description="proportional gain")
    ki: float = param(50.0, unit="1/s²", symbol="k_i", ge=0.0, description="integral gain")
    name = "raises_on_sample"
    title = "GP"
    summary = "PI on each velocity channel through the nominal inertia"
    state = ("z_v", "z_w")


@jit_inline
def _law(k, s, e_v, e_w, vc_dot, wc_dot, xc, pn, u_max):
    gain = np.linalg.inv(np.zeros((2, 2)))[0, 0]          # LinAlgError: singular matrix
    a_v = gain * vc_dot + k.kp * e_v + k.ki * xc[0]
    a_w = wc_dot + k.kp * e_w + k.ki * xc[1]
    u1 = pn.R * pn.M_v * a_v
    u2 = pn.R * pn.M_w * a_w / pn.L
    return 0.5 * (u1 + u2), 0.5 * (u1 - u2), (e_v, e_w), math.nan, math.nan


@jit_inline
def _init(k, e_v, e_w):
    return 0.0, 0.0


RaisesOnSample.law = _law
RaisesOnSample.init = _init
register(RaisesOnSample)
