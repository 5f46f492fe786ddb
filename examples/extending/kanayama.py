"""A tracking law of your own: Kanayama's law with an unscaled heading term, in one file.

    v_c = v_r cos e_θ + k_x e_x
    ω_c = ω_r + k_y v_r e_y + k_θ sin e_θ

KBBC scales the heading term by ``v_r`` (``k₃ v_r sin e_θ``); here it is not, so the heading
is corrected at the same rate however slowly the reference moves. With perfect velocity
tracking ``V = (e_x² + e_y²)/2 + (1 − cos e_θ)/k_y`` has ``V̇ = −k_x e_x² − (k_θ/k_y) sin² e_θ``.
The commands' time derivatives (the velocity loops' feed-forward) are exact, from the error
kinematics with the measured ``v, ω``.

In a scenario (the file relative to the scenario file):

    [controller]
    tracking = "kanayama.py:Kanayama"
    [controller.kanayama]
    k_theta = 8.0

Y. Kanayama, Y. Kimura, F. Miyazaki, T. Noguchi, "A stable tracking control method for an
autonomous mobile robot", IEEE ICRA 1990.
"""

from __future__ import annotations

import dataclasses
import math

import numba

from ddmr.control import TrackingLaw, param, register_tracking
from ddmr.control.backstepping import tracking_errors


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class Kanayama(TrackingLaw):
    """Kanayama's tracking law, its heading term not scaled by the reference speed."""

    k_x: float = param(1.5, unit="1/s", symbol="k_x", gt=0.0, description="along-track gain")
    k_y: float = param(100.0, unit="1/m^2", symbol="k_y", gt=0.0, description="cross-track gain (times v_r)")
    k_theta: float = param(8.0, unit="1/s", symbol="k_θ", gt=0.0, description="heading gain")
    name = "kanayama"
    title = "Kanayama"
    summary = "Kanayama's law, the heading term not scaled by v_r"


# Compiled, inlined into ddmr's kernels (no cache=True: ddmr caches the kernels, once per
# version of this file). It must not raise: return NaN instead, the run then diverges.
@numba.njit(inline="always", error_model="numpy")
def kanayama_law(c, s, ref):
    ex, ey, eth = tracking_errors(s[0], s[1], s[2], ref)
    v, omega = s[3], s[4]
    vr, wr, vdr, wdr = ref[3], ref[4], ref[5], ref[6]
    se, ce = math.sin(eth), math.cos(eth)
    vc = vr * ce + c.k_x * ex
    wc = wr + c.k_y * vr * ey + c.k_theta * se
    exd = omega * ey - v + vr * ce             # the error kinematics
    eyd = -omega * ex + vr * se
    ethd = wr - omega
    vcd = vdr * ce - vr * se * ethd + c.k_x * exd
    wcd = wdr + c.k_y * (vdr * ey + vr * eyd) + c.k_theta * ce * ethd
    lyap = 0.5 * (ex * ex + ey * ey) + (1.0 - ce) / c.k_y
    return ex, ey, eth, vc, wc, vcd, wcd, lyap


Kanayama.law = kanayama_law
register_tracking(Kanayama)
