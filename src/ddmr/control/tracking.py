"""The cascade: a tracking law outside (KBBC by default), a velocity loop inside (paper Fig 3)."""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple


from .._jit import jit_inline
from .._vecmath import fmax
from ..model.plant import OMEGA, V, Plant
from .backstepping import Backstepping
from .dispatch import loop_init, loop_law, tracking_law
from .pid import PIDVelocity
from .protocol import (N_LOOP_STATE, TRACKING_REGISTRY, TrackingLaw, VelocityLoop, kernel_loop_consts,
                       kernel_tracking_consts)

#: The controller's state: the velocity loop's slots, then the previous (limited) v_c, ω_c.
N_CTRL_STATE = N_LOOP_STATE + 2
_PREV = N_LOOP_STATE
#: What the controller reports at each sample: the errors it saw (on the measured pose),
#: its commands, sliding surfaces, Lyapunov function, and 1 where the command limits changed
#: ``(v_c, ω_c)`` (0 elsewhere).
INFO_LABELS = ("e_x_measured", "e_y_measured", "e_theta_measured", "v_c", "omega_c", "sigma_1", "sigma_2",
               "lyapunov", "command_limited")
N_INFO = len(INFO_LABELS)
#: Where :data:`INFO_LABELS` has ``command_limited``.
LIMITED = INFO_LABELS.index("command_limited")


class ControllerConsts(NamedTuple):
    """Flat constants of the whole controller for the compiled kernels: the velocity loop's
    (:func:`ddmr.control.protocol.kernel_loop_consts`, whose type the kernels are
    specialised on; first, so that its kind is the first number of a flattened row), the
    tracking law's (:func:`ddmr.control.protocol.kernel_tracking_consts`, its kind right
    after the loop's constants), then the cascade's."""

    loop: tuple
    track: tuple
    u_max: float
    limits: float                   # 1: apply the command limits below
    v_max: float
    a_v_max: float
    w_max: float
    a_w_max: float
    wheel_max: float
    period: float                   # control period [s], for the acceleration limits


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class TrackingController:
    """A tracking law (``kinematic``, KBBC by default) producing ``(v_c, ω_c)`` and a
    velocity loop producing the wheel commands.

    >>> from ddmr.control import SlidingModeVelocity
    >>> TrackingController(velocity=SlidingModeVelocity()).name
    'smc'
    """

    kinematic: TrackingLaw = Backstepping()
    velocity: VelocityLoop = PIDVelocity()

    def __post_init__(self) -> None:
        if not (isinstance(self.kinematic, TrackingLaw)
                and TRACKING_REGISTRY.get(self.kinematic.name) is type(self.kinematic)):
            raise TypeError(f"`kinematic` must be a registered tracking law ({', '.join(TRACKING_REGISTRY)}), "
                            f"got {type(self.kinematic).__name__}.")
        from .protocol import REGISTRY
        if not (isinstance(self.velocity, VelocityLoop) and REGISTRY.get(self.velocity.name) is type(self.velocity)):
            raise TypeError(f"`velocity` must be a registered velocity loop ({', '.join(REGISTRY)}), "
                            f"got {type(self.velocity).__name__}.")

    @property
    def name(self) -> str:
        """The velocity loop's name."""
        return self.velocity.name

    @property
    def label(self) -> str:
        """``TRACKING+LOOP``, e.g. ``"kbbc+pid"``."""
        return f"{self.kinematic.name}+{self.velocity.name}"

    def consts(self, nominal: Plant, *, limits=None, period_s: float = 1.0) -> ControllerConsts:
        """Constants for the kernels, with ``nominal`` the plant the controller believes in,
        optional :class:`ddmr.sim.disturbances.CommandLimits` and the control period [s]."""
        lim = dict(limits=0.0, v_max=math.inf, a_v_max=math.inf, w_max=math.inf, a_w_max=math.inf,
                   wheel_max=math.inf)
        if limits is not None and limits.active:
            lim = dict(limits=1.0, v_max=limits.linear_x_max_velocity,
                       a_v_max=limits.linear_x_max_acceleration,
                       w_max=limits.angular_z_max_velocity,
                       a_w_max=limits.angular_z_max_acceleration,
                       wheel_max=limits.wheel_max_velocity)
        if nominal.takes_wheel_speeds and self.velocity.name != "none":
            raise ValueError(f"velocity-controlled wheels (actuator.kind = {nominal.actuator.name!r}) take "
                             f"wheel-speed commands from velocity_loop 'none', not from {self.velocity.name!r}")
        return ControllerConsts(loop=kernel_loop_consts(self.velocity, nominal),
                                track=kernel_tracking_consts(self.kinematic, nominal),
                                u_max=nominal.input_limit, period=period_s, **lim)

    def sample_period_limit_s(self, *, named: bool = False):
        """Smallest time constant of the velocity loop's filters in use (derivative filter,
        anti-windup, equivalent-control and error filters): a sampled loop's period must not
        exceed it (forward Euler on ``ẋ = −x/τ`` is stable only for ``T < 2τ``; ``T <= τ``
        keeps it monotone). A filter the law does not use (a PID with ``kd = 0``, SMC's error
        filter unless ``error_rate="filter"`` at the voltage level) does not count;
        ``math.inf`` if none is in use. With ``named``, ``(τ, field)``: the field of the
        velocity loop that sets it.

        >>> from ddmr.control import SlidingModeVelocity
        >>> TrackingController(velocity=SlidingModeVelocity()).sample_period_limit_s(named=True)
        (0.005, 'equivalent_filter_s')
        """
        return self.velocity.sample_period_limit_s(named=named)


@jit_inline
def _clip(x, lo, hi):
    return lo if x < lo else (hi if x > hi else x)


@jit_inline
def limit_commands(vc, wc, v_prev, w_prev, cc, pn):
    """``(v_c, ω_c)`` after the limits of ``cc``: velocities first (each channel, then both
    scaled to the wheel-speed limit), then accelerations (as ROS's speed limiter orders them).
    The acceleration limits win: on their way to a new command the wheels may briefly pass
    the wheel-speed limit."""
    vc = _clip(vc, -cc.v_max, cc.v_max)
    wc = _clip(wc, -cc.w_max, cc.w_max)
    fastest = fmax(abs(vc + pn.L * wc), abs(vc - pn.L * wc)) / pn.R
    if fastest > cc.wheel_max:
        scale = cc.wheel_max / fastest
        vc *= scale
        wc *= scale
    dv = cc.a_v_max * cc.period
    dw = cc.a_w_max * cc.period
    return _clip(vc, v_prev - dv, v_prev + dv), _clip(wc, w_prev - dw, w_prev + dw)


@jit_inline
def controller_law(s, xc, ref, cc, pn):
    """The cascade on the measured state ``s`` and controller state ``xc`` (arrays or
    N_CTRL_STATE-tuples): returns ``(u_R, u_L, ẋc, info)``, the raw wheel commands, the rates
    of the controller state (an N_CTRL_STATE-tuple) and :data:`INFO_LABELS` (an
    N_INFO-tuple). ``pn`` is the nominal plant's :class:`PlantConsts`. Scalars in, scalars
    out, so that a loop over runs vectorises.
    """
    ex, ey, eth, vc, wc, vcd, wcd, lyap = tracking_law(cc.track, s, ref)
    if cc.limits > 0.0:
        vl, wl = limit_commands(vc, wc, xc[_PREV], xc[_PREV + 1], cc, pn)
        limited = 1.0 if (vl != vc or wl != wc) else 0.0
        vc, wc = vl, wl
        # the previous command, advanced exactly to this one by the sampled Euler update
        dp_v = (vc - xc[_PREV]) / cc.period
        dp_w = (wc - xc[_PREV + 1]) / cc.period
    else:
        limited = 0.0
        dp_v = 0.0
        dp_w = 0.0
    e_v = vc - s[V]
    e_w = wc - s[OMEGA]
    u_r, u_l, d, s_v, s_w = loop_law(cc.loop, s, e_v, e_w, vcd, wcd, xc, pn, cc.u_max)
    return (u_r, u_l, (d[0], d[1], d[2], d[3], d[4], d[5], dp_v, dp_w),
            (ex, ey, eth, vc, wc, s_v, s_w, lyap, limited))


@jit_inline
def controller_eval(s, xc, ref, cc, pn, dxc, info):
    """:func:`controller_law`, writing the rates into ``dxc`` (N_CTRL_STATE,) and the info
    into ``info`` (N_INFO,); returns the raw wheel commands ``(u_R, u_L)``."""
    u_r, u_l, d, inf = controller_law(s, xc, ref, cc, pn)
    for j in range(N_CTRL_STATE):
        dxc[j] = d[j]
    for j in range(N_INFO):
        info[j] = inf[j]
    return u_r, u_l


@jit_inline
def controller_init(s, ref, cc, xc):
    """Initial controller state: the velocity loop's ``init`` on the first errors, the
    previous command at the measured velocity."""
    ex, ey, eth, vc, wc, vcd, wcd, lyap = tracking_law(cc.track, s, ref)
    slots = loop_init(cc.loop, vc - s[V], wc - s[OMEGA])
    for j in range(N_LOOP_STATE):
        xc[j] = slots[j]
    xc[_PREV] = s[V]
    xc[_PREV + 1] = s[OMEGA]
