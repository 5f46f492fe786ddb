"""Super-twisting (second-order sliding-mode) velocity loop.

Per channel, on the velocity error ``σ = e = v_c − v`` (relative degree 1 in the wheel
torques, as for the torque-level SMC of :mod:`ddmr.control.sliding_mode`)::

    u = b̂⁻¹ (v̇_c − f̂ + k₁ |σ|^½ sgn σ + z),      ż = k₂ sgn σ

with ``f̂, b̂`` the nominal model's drift and input gain (``v̇ = f + b u``). On the real
plant ``σ̇ = −k₁ |σ|^½ sgn σ − z + ρ``, ``ρ`` what the nominal model gets wrong (a payload,
a mismatch): with ``x₂ = ρ − z`` this is Levant's super-twisting algorithm::

    σ̇ = −k₁ |σ|^½ sgn σ + x₂,      ẋ₂ = −k₂ sgn σ + ρ̇

which reaches ``σ = σ̇ = 0`` in finite time for ``|ρ̇| <= L`` with Levant's gains
``k₁ = 1.5 √L``, ``k₂ = 1.1 L``; Moreno & Osorio prove it with the strict Lyapunov
function ``V = ζᵀ P ζ``, ``ζ = (|σ|^½ sgn σ, x₂)``, which also bounds the reaching time.
The command is continuous (the discontinuity is integrated, in ``z``): unlike the
first-order ``sgn`` law, a sampled super-twisting loop does not chatter at the sample rate
(its error is ``O(T²)`` in ``σ``). With DC motors the torques become armature voltages
through the nominal motor (the inductance neglected), as for the torque-level SMC.

References
----------
A. Levant, "Sliding order and sliding accuracy in sliding mode control", Int. J. Control
58(6), 1993; "Robust exact differentiation via sliding mode technique", Automatica 34(3),
1998 (the gain rule).
J. A. Moreno, M. Osorio, "Strict Lyapunov functions for the super-twisting algorithm",
IEEE Trans. Automatic Control 57(4), 2012.
"""

from __future__ import annotations

import dataclasses
import math

from .._jit import jit_inline
from ..model.plant import OMEGA, V
from .protocol import VelocityLoop, param, register
from .sliding_mode import torque_commands, torque_level_model


def levant_gains(lipschitz: float) -> tuple[float, float]:
    """Levant's ``(k₁, k₂) = (1.5 √L, 1.1 L)`` for a perturbation whose rate is at most ``L``.

    >>> levant_gains(100.0)
    (15.0, 110.00000000000001)
    """
    return 1.5 * math.sqrt(lipschitz), 1.1 * lipschitz


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class SuperTwistingVelocity(VelocityLoop):
    """Super-twisting control of ``(v, ω)``; the defaults are Levant's gains for ``L = 400``
    (``v`` channel, m/s³) and ``L = 4000`` (``ω`` channel, rad/s³), tuned so that the
    paper's robot tracks the paper's path at 1 kHz (``docs/controllers.md``)."""

    k1_v: float = param(30.0, unit="m^0.5/s^1.5", symbol="k₁ᵥ", gt=0.0, log=True,
                        description="gain of |sigma|^(1/2) sgn(sigma), v channel")
    k2_v: float = param(440.0, unit="m/s^3", symbol="k₂ᵥ", gt=0.0, log=True,
                        description="integral (twisting) gain, v channel")
    k1_w: float = param(94.9, unit="rad^0.5/s^1.5", symbol="k₁ω", gt=0.0, log=True,
                        description="gain of |sigma|^(1/2) sgn(sigma), omega channel")
    k2_w: float = param(4400.0, unit="rad/s^3", symbol="k₂ω", gt=0.0, log=True,
                        description="integral (twisting) gain, omega channel")
    name = "sta"
    title = "STA"
    summary = "super-twisting second-order sliding mode (Levant; Moreno & Osorio)"
    state = ("z_v", "z_w")
    builtin = True


@jit_inline
def _sgn(x):
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@jit_inline
def _sta_law(k, s, e_v, e_w, vc_dot, wc_dot, xc, pn, u_max):
    f_v, f_w, b_v, b_w = torque_level_model(s[V], s[OMEGA], pn)
    g_v = _sgn(e_v)
    g_w = _sgn(e_w)
    u1 = (vc_dot - f_v + k.k1_v * math.sqrt(abs(e_v)) * g_v + xc[0]) / b_v
    u2 = (wc_dot - f_w + k.k1_w * math.sqrt(abs(e_w)) * g_w + xc[1]) / b_w
    u_r, u_l = torque_commands(u1, u2, s, pn)
    return u_r, u_l, (k.k2_v * g_v, k.k2_w * g_w), e_v, e_w


@jit_inline
def _sta_init(k, e_v, e_w):
    """The integral terms start at 0."""
    return 0.0, 0.0


SuperTwistingVelocity.law = _sta_law
SuperTwistingVelocity.init = _sta_init
register(SuperTwistingVelocity)
