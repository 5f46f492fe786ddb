"""The cascade: kinematic backstepping outside, a velocity loop inside (paper Fig 3)."""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple


from .._jit import jit_inline
from .._vecmath import fmax
from ..model.plant import OMEGA, THETA, V, X, Y, Plant
from .backstepping import Backstepping, backstepping
from .base import VelocityLoop
from .pid import PIDVelocity, pid_law
from .sliding_mode import SlidingModeVelocity, smc_law

LOOP_PID = 0
LOOP_SMC = 1
N_CTRL_STATE = 8   # loop states 0-5; 6, 7: the previous (limited) v_c, ω_c
#: What the controller reports at each sample: the errors it saw (on the measured pose),
#: its commands, sliding surfaces, Lyapunov function, and 1 where the command limits changed
#: ``(v_c, ω_c)`` (0 elsewhere).
INFO_LABELS = ("e_x_measured", "e_y_measured", "e_theta_measured", "v_c", "omega_c", "sigma_1", "sigma_2",
               "lyapunov", "command_limited")
N_INFO = len(INFO_LABELS)


class ControllerConsts(NamedTuple):
    """Flat constants of the whole controller for the compiled kernels."""

    loop: int
    k1: float
    k2: float
    k3: float
    u_max: float
    kp_v: float = 0.0
    ki_v: float = 0.0
    kd_v: float = 0.0
    kp_w: float = 0.0
    ki_w: float = 0.0
    kd_w: float = 0.0
    tau_d: float = 1.0
    aw_v: float = 0.0
    aw_w: float = 0.0
    alpha_v: float = 0.0
    alpha_w: float = 0.0
    gamma_v: float = 0.0
    gamma_w: float = 0.0
    tau_f: float = 1.0
    phi_v: float = 0.0
    phi_w: float = 0.0
    rate_filter: float = 0.0
    voltage_level: float = 0.0
    tau_e: float = 1.0
    limits: float = 0.0             # 1: apply the command limits below
    v_max: float = math.inf
    a_v_max: float = math.inf
    w_max: float = math.inf
    a_w_max: float = math.inf
    wheel_max: float = math.inf
    period: float = 1.0             # control period [s], for the acceleration limits


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class TrackingController:
    """KBBC producing ``(v_c, ω_c)`` and a velocity loop producing the wheel commands.

    >>> TrackingController(velocity=SlidingModeVelocity()).name
    'smc'
    """

    kinematic: Backstepping = Backstepping()
    velocity: VelocityLoop = PIDVelocity()

    def __post_init__(self) -> None:
        if not isinstance(self.kinematic, Backstepping):
            raise TypeError(f"`kinematic` must be Backstepping, got {self.kinematic!r}.")
        if not isinstance(self.velocity, (PIDVelocity, SlidingModeVelocity)):
            raise TypeError("`velocity` must be PIDVelocity or SlidingModeVelocity, "
                            f"got {type(self.velocity).__name__}.")

    @property
    def name(self) -> str:
        return self.velocity.name

    def consts(self, nominal: Plant, *, limits=None, period_s: float = 1.0) -> ControllerConsts:
        """Constants for the kernels, with ``nominal`` the plant the controller believes in,
        optional :class:`ddmr.sim.disturbances.CommandLimits` and the control period [s]."""
        loop = LOOP_PID if isinstance(self.velocity, PIDVelocity) else LOOP_SMC
        k = self.kinematic
        extra = {}
        if limits is not None and limits.active:
            extra = dict(limits=1.0, v_max=limits.linear_x_max_velocity,
                         a_v_max=limits.linear_x_max_acceleration,
                         w_max=limits.angular_z_max_velocity,
                         a_w_max=limits.angular_z_max_acceleration,
                         wheel_max=limits.wheel_max_velocity)
        return ControllerConsts(loop=loop, k1=k.k1, k2=k.k2, k3=k.k3,
                                u_max=nominal.input_limit, period=period_s, **extra,
                                **self.velocity.kernel_params(nominal))

    def sample_period_limit_s(self, *, named: bool = False):
        """Smallest time constant of the filters in use (derivative filter, anti-windup,
        equivalent-control and error filters): a sampled loop's period must not exceed it
        (forward Euler on ``ẋ = −x/τ`` is stable only for ``T < 2τ``; ``T <= τ`` keeps it
        monotone). A filter the law does not use (a PID with ``kd = 0``, SMC's error filter
        unless ``error_rate="filter"`` at the voltage level) does not count; ``math.inf`` if
        none is in use. With ``named``, ``(τ, field)``: the field of the velocity loop that sets it.

        >>> TrackingController(velocity=SlidingModeVelocity()).sample_period_limit_s(named=True)
        (0.005, 'equivalent_filter_s')
        """
        v = self.velocity
        if isinstance(v, PIDVelocity):
            return v.shortest_time_constant_s(named=named)
        taus = [(v.equivalent_filter_s, "equivalent_filter_s")]
        if v.error_rate == "filter" and v.input_level == "voltage":
            taus.append((v.error_filter_s, "error_filter_s"))
        best = min(taus, key=lambda pair: pair[0])
        return best if named else best[0]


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
    8-tuples): returns ``(u_R, u_L, ẋc, info)``, the raw wheel commands, the rates of the
    controller state (an 8-tuple) and :data:`INFO_LABELS` (an N_INFO-tuple). ``pn`` is the
    nominal plant's :class:`PlantConsts`. Scalars in, scalars out, so that a loop over runs
    vectorises.
    """
    ex, ey, eth, vc, wc, vcd, wcd, lyap = backstepping(
        s[X], s[Y], s[THETA], s[V], s[OMEGA], ref, cc.k1, cc.k2, cc.k3)
    if cc.limits > 0.0:
        vl, wl = limit_commands(vc, wc, xc[6], xc[7], cc, pn)
        limited = 1.0 if (vl != vc or wl != wc) else 0.0
        vc, wc = vl, wl
        # the previous command, advanced exactly to this one by the sampled Euler update
        d6 = (vc - xc[6]) / cc.period
        d7 = (wc - xc[7]) / cc.period
    else:
        limited = 0.0
        d6 = 0.0
        d7 = 0.0
    e_v = vc - s[V]
    e_w = wc - s[OMEGA]
    if cc.loop == LOOP_PID:
        u_r, u_l, d0, d1, d2, d3, d4, d5 = pid_law(e_v, e_w, xc, cc, cc.u_max)
        s_v = math.nan
        s_w = math.nan
    else:
        u_r, u_l, d0, d1, d2, d3, d4, d5, s_v, s_w = smc_law(s, e_v, e_w, vcd, wcd, xc, cc, pn)
    return (u_r, u_l, (d0, d1, d2, d3, d4, d5, d6, d7), (ex, ey, eth, vc, wc, s_v, s_w, lyap, limited))


@jit_inline
def controller_eval(s, xc, ref, cc, pn, dxc, info):
    """:func:`controller_law`, writing the rates into ``dxc`` (8,) and the info into
    ``info`` (N_INFO,); returns the raw wheel commands ``(u_R, u_L)``."""
    u_r, u_l, d, inf = controller_law(s, xc, ref, cc, pn)
    for j in range(N_CTRL_STATE):
        dxc[j] = d[j]
    for j in range(N_INFO):
        info[j] = inf[j]
    return u_r, u_l


@jit_inline
def controller_init(s, ref, cc, xc):
    """Initial controller state: integrators and ``û_eq`` at 0, filters at the first error,
    the previous command at the measured velocity."""
    ex, ey, eth, vc, wc, vcd, wcd, lyap = backstepping(
        s[X], s[Y], s[THETA], s[V], s[OMEGA], ref, cc.k1, cc.k2, cc.k3)
    for j in range(N_CTRL_STATE):
        xc[j] = 0.0
    e_v = vc - s[V]
    e_w = wc - s[OMEGA]
    if cc.loop == LOOP_PID:
        xc[2] = e_v
        xc[3] = e_w
    else:
        xc[4] = e_v
        xc[5] = e_w
    xc[6] = s[V]
    xc[7] = s[OMEGA]

