"""A plug-in that writes a file as it is imported (beside itself): reading results must never import it."""

import dataclasses
from pathlib import Path

Path(__file__).with_name("imported.txt").write_text("imported\n")
import math

import numba

from ddmr.control import VelocityLoop, param, register

jit_inline = numba.njit(inline="always", error_model="numpy")


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class WritesAtImport(VelocityLoop):
    """PI on v and ω."""

    kp: float = param(20.0, unit="1/s", symbol="k_p", gt=0.0, description="proportional gain")
    ki: float = param(50.0, unit="1/s²", symbol="k_i", ge=0.0, description="integral gain")
    name = "writes_at_import"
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


WritesAtImport.law = _law
WritesAtImport.init = _init
register(WritesAtImport)
