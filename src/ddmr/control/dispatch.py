"""The compiled dispatch of the kernels to the velocity loop and the tracking law that run:
the kernels are specialised on the type of each part's ``Consts``, and numba's overloads
below generate, per type, the call (or for ddmr's own loops, the branch) that
:meth:`ddmr.control.protocol.Family.dispatch` writes."""

from __future__ import annotations

from .._jit import on_ready
from .protocol import LOOPS, N_LOOP_STATE, TRACKING


def loop_law(k, s, e_v, e_w, vc_dot, wc_dot, xc, pn, u_max):
    """``(u_R, u_L, rates, sigma_1, sigma_2)`` of the loop whose kernel constants are ``k``,
    the rates padded to :data:`N_LOOP_STATE` (compiled: generated per type)."""
    own = LOOPS.own(k)
    u_r, u_l, rates, s1, s2 = LOOPS.by_consts[type(own)].law(own, s, e_v, e_w, vc_dot, wc_dot, xc, pn, u_max)
    return u_r, u_l, tuple(rates) + (0.0,) * (N_LOOP_STATE - len(rates)), s1, s2


def loop_init(k, e_v, e_w):
    """The initial slots of the loop whose kernel constants are ``k``, padded to :data:`N_LOOP_STATE`."""
    own = LOOPS.own(k)
    slots = LOOPS.by_consts[type(own)].init(own, e_v, e_w)
    return tuple(slots) + (0.0,) * (N_LOOP_STATE - len(slots))


def tracking_law(k, s, ref):
    """``(e_x, e_y, e_θ, v_c, ω_c, v̇_c, ω̇_c, V)`` of the tracking law whose kernel
    constants are ``k`` (compiled: generated per type)."""
    own = TRACKING.own(k)
    return TRACKING.by_consts[type(own)].law(own, s, ref)


def _padded(items: list[str]) -> str:
    return "(" + ", ".join(items + ["0.0"] * (N_LOOP_STATE - len(items))) + ",)"


def _loop_law_impl(k, s, e_v, e_w, vc_dot, wc_dot, xc, pn, u_max):
    return LOOPS.dispatch(k, "law", "s, e_v, e_w, vc_dot, wc_dot, xc, pn, u_max",
                          lambda c: f"r[0], r[1], {_padded([f'r[2][{j}]' for j in range(len(c.state))])}, r[3], r[4]")


def _loop_init_impl(k, e_v, e_w):
    return LOOPS.dispatch(k, "init", "e_v, e_w", lambda c: _padded([f"r[{j}]" for j in range(len(c.state))]))


def _tracking_law_impl(k, s, ref):
    return TRACKING.dispatch(k, "law", "s, ref", lambda _: "r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7]")


@on_ready
def _register_dispatch():
    """numba's inlined dispatch of the three (generated per type), once numba is imported."""
    from numba.extending import overload
    overload(loop_law, inline="always")(_loop_law_impl)
    overload(loop_init, inline="always")(_loop_init_impl)
    overload(tracking_law, inline="always")(_tracking_law_impl)
