"""``velocity_loop = "none"``: ideal velocity tracking, the baseline that shows a tracking law alone.

There is no velocity loop: the wheels of an ideal velocity-controlled drive
(:class:`ddmr.model.plant.IdealVelocity`, ``actuator.kind = "velocity"``) are commanded the
speeds that make the nominal unicycle move at the tracking law's ``(v_c, ω_c)``::

    ω_R = (v_c + L ω_c) / R,      ω_L = (v_c − L ω_c) / R           (R, L: the nominal geometry)

and turn at them at once. With the real geometry equal to the nominal one, the robot moves
at exactly ``(v_c, ω_c)`` (to a rounding: ``v_c`` is rebuilt as ``v + (v_c − v)``); a
mismatch of wheel radius or track shows as a velocity error, as on a robot whose drives
hold their wheel speeds but whose odometry constants are off. Delay, command limits, noise
and encoders act as with any loop.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

from .._jit import jit_inline
from .protocol import VelocityLoop, register


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class IdealVelocityLoop(VelocityLoop):
    """No velocity loop: the commands go to ideal velocity-controlled wheels."""

    name = "none"
    title = "ideal"
    summary = "no velocity loop: ideal velocity tracking on ideal velocity-controlled wheels (actuator.kind = velocity)"
    builtin = True

    class Consts(NamedTuple):
        """It has no parameters; the kernels need a type to specialise on."""

        placeholder: float

    def kernel_values(self, nominal) -> dict[str, float]:
        return {"placeholder": 0.0}

    def check_plant(self, nominal) -> None:
        if not nominal.takes_wheel_speeds:
            raise ValueError("velocity_loop 'none' (ideal velocity tracking) drives velocity-controlled wheels: set "
                             "actuator.kind = \"velocity\" or \"velocity_lag\" (Plant(actuator=IdealVelocity()))")


@jit_inline
def _none_law(k, s, e_v, e_w, vc_dot, wc_dot, xc, pn, u_max):
    vc = s[3] + e_v
    wc = s[4] + e_w
    return (vc + pn.L * wc) / pn.R, (vc - pn.L * wc) / pn.R, (), float("nan"), float("nan")


@jit_inline
def _none_init(k, e_v, e_w):
    return ()


IdealVelocityLoop.law = _none_law
IdealVelocityLoop.init = _none_init
register(IdealVelocityLoop)
