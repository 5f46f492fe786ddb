"""PID velocity loop with filtered derivative and back-calculation anti-windup (paper §9).

One PID per channel on ``e_v = v_c − v`` and ``e_ω = ω_c − ω``; the outputs are the
common-mode and differential commands ``u_1, u_2`` (paper Eq A.23), and the wheels get
``u_R = (u_1 + u_2)/2``, ``u_L = (u_1 − u_2)/2`` (volts with DC motors, N m with ideal
torque). Per channel::

    u   = K_p e + I + D
    D   = K_d (e − z)/τ_d,       ż = (e − z)/τ_d           (derivative through 1/(τ_d s + 1))
    İ   = K_i e + (u_sat − u)/T_t                            (back-calculation, Åström)

``u_sat`` is ``u`` after the wheel commands are clipped to the actuator limit. Sampled,
the states are advanced by forward Euler; with ``τ_d`` equal to the sample period the
derivative is then exactly the backward difference ``(e_k − e_{k−1})/T``.

References
----------
K. J. Åström, T. Hägglund, *Advanced PID Control*, ISA, 2006, §3.5 (anti-windup).
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

from .._jit import jit_inline
from ..model.motor import saturate
from ..model.plant import Plant
from .protocol import VelocityLoop, check_params, declarations, param, register


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class PIDGains:
    """Gains of one channel: ``kp`` [cmd per m/s or rad/s], ``ki`` [.. /s], ``kd`` [.. s], all >= 0."""

    kp: float = param(unit="V or N m per m/s or rad/s", symbol="K_p", ge=0.0, log=True,
                      description="proportional gain")
    ki: float = param(0.0, unit="V or N m per m or rad", symbol="K_i", ge=0.0, log=True,
                      description="integral gain")
    kd: float = param(0.0, unit="V s or N m s per m/s or rad/s", symbol="K_d", ge=0.0, log=True,
                      description="derivative gain")

    def __post_init__(self) -> None:
        check_params(self)


PAPER_PID = PIDGains(kp=95.0, ki=65.0, kd=2.55)


def _paper_channel():
    fields = [(f.name, float, param(getattr(PAPER_PID, f.name), **{k: v for k, v in f.metadata["ddmr"].items()
                                                                     if k not in ("section",)}))
              for f in dataclasses.fields(PIDGains)]
    cls = dataclasses.make_dataclass("PIDChannel", fields, frozen=True, kw_only=True)
    cls.__doc__ = "PID gains of one channel."
    return cls


_PaperChannel = _paper_channel()      # the scenario's [controller.pid.angular]: the paper's defaults


class PIDConsts(NamedTuple):
    """The PID's constants in the compiled law."""

    kp_v: float
    ki_v: float
    kd_v: float
    kp_w: float
    ki_w: float
    kd_w: float
    tau_d: float    # derivative filter [s] (inf when unused)
    aw_v: float     # 1/T_t of the anti-windup, v channel [1/s] (0: off)
    aw_w: float


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class PIDVelocity(VelocityLoop):
    """PID on both velocity channels. Defaults are the paper's gains (Table A2) on both.

    Attributes
    ----------
    linear, angular : PIDGains
        Gains of the ``v`` and ``ω`` channels.
    derivative_filter_s : float
        ``τ_d`` [s], > 0: time constant of the derivative's low-pass filter. The paper
        gives none; 5 ms is our default (SPEC §4 measures with it).
    anti_windup : bool
        Back-calculation anti-windup on (default) or off.
    tracking_time_s : float or None
        ``T_t`` [s], > 0. ``None``: Åström's rule ``√(T_i T_d)`` (``T_i`` if ``kd = 0``).
    """

    linear: PIDGains = PAPER_PID
    angular: PIDGains = PAPER_PID
    derivative_filter_s: float = param(0.005, unit="s", symbol="τ_d", gt=0.0,
                                       description="derivative low-pass time constant")
    anti_windup: bool = param(True, description="back-calculation anti-windup on/off")
    tracking_time_s: float | None = param(None, unit="s", symbol="T_t", gt=0.0,
                                          description="anti-windup tracking time; unset: sqrt(T_i T_d)")
    name = "pid"
    title = "PID"
    summary = "PID velocity loop; kp, ki, kd act on both channels unless `angular` is given (paper §9)"
    state = ("I_v", "I_w", "z_v", "z_w")
    Consts = PIDConsts
    builtin = True

    def __post_init__(self) -> None:
        for name in ("linear", "angular"):
            if not isinstance(getattr(self, name), PIDGains):
                raise TypeError(f"`{name}` must be PIDGains, got {getattr(self, name)!r}.")
        check_params(self)

    @classmethod
    def section_declarations(cls) -> dict[str, dict]:
        """The scenario section ``[controller.pid]``: ``kp, ki, kd`` act on both channels
        unless ``angular`` (a table of ``kp, ki, kd``) is given."""
        gains = {name: dict(d, default=getattr(PAPER_PID, name)) for name, d in declarations(PIDGains).items()}
        angular = dict(type=_PaperChannel, default=None, description="separate gains for the omega channel",
                       unit="-", symbol="", section=True, choices=None)
        return {**gains, "angular": angular, **declarations(cls)}

    @classmethod
    def from_section(cls, data: dict) -> PIDVelocity:
        data = dict(data)
        linear = PIDGains(kp=data.pop("kp"), ki=data.pop("ki"), kd=data.pop("kd"))
        angular = data.pop("angular")
        return cls(linear=linear, angular=linear if angular is None else PIDGains(**angular), **data)

    def section_values(self) -> dict:
        """This loop as the values of its scenario section (the inverse of :meth:`from_section`)."""
        out = dataclasses.asdict(self.linear)
        out["angular"] = None if self.angular == self.linear else dataclasses.asdict(self.angular)
        return {**out, "derivative_filter_s": self.derivative_filter_s, "anti_windup": self.anti_windup,
                "tracking_time_s": self.tracking_time_s}

    def _tracking_time(self, g: PIDGains) -> float:
        if self.tracking_time_s is not None:
            return self.tracking_time_s
        if g.ki == 0.0:
            return math.inf
        t_i = g.kp / g.ki if g.kp > 0 else 1.0
        t_t = math.sqrt(t_i * g.kd / g.kp) if (g.kd > 0 and g.kp > 0) else t_i
        if not t_t > 0.0:
            raise ValueError(f"gains kp={g.kp!r}, ki={g.ki!r}, kd={g.kd!r} give an anti-windup "
                             f"tracking time T_t = sqrt(T_i T_d) of {t_t!r} s; set `tracking_time_s`.")
        return t_t

    def shortest_time_constant_s(self, *, named: bool = False):
        """The smallest time constant of the filters in use [s]: ``τ_d`` (unless ``kd = 0`` on
        both channels: the derivative filter is then unused) and, with anti-windup, ``T_t``
        (infinite without integral action and an explicit ``tracking_time_s``); ``math.inf``
        if none is in use. With ``named``, ``(τ, field)``: the field that sets it
        (``"derivative_filter_s"`` or ``"tracking_time_s"``).

        >>> PIDVelocity(linear=PIDGains(kp=1.0), angular=PIDGains(kp=1.0)).shortest_time_constant_s()
        inf
        """
        taus = [(math.inf, "")]
        if self.linear.kd > 0.0 or self.angular.kd > 0.0:
            taus.append((self.derivative_filter_s, "derivative_filter_s"))
        if self.anti_windup:
            taus += [(self._tracking_time(g), "tracking_time_s") for g in (self.linear, self.angular)]
        best = min(taus, key=lambda pair: pair[0])
        return best if named else best[0]

    def sample_period_limit_s(self, *, named: bool = False):
        return self.shortest_time_constant_s(named=named)

    @classmethod
    def retune_hints(cls) -> tuple[str, str]:
        return "controller.pid.kp, ki, kd", "lower the gains (controller.pid.kp, ki, kd; docs/gains.md)"

    def kernel_values(self, nominal: Plant) -> dict[str, float]:
        aw = 1.0 if self.anti_windup else 0.0
        return dict(kp_v=self.linear.kp, ki_v=self.linear.ki, kd_v=self.linear.kd,
                    kp_w=self.angular.kp, ki_w=self.angular.ki, kd_w=self.angular.kd,
                    # an unused derivative filter (kd = 0) stands still, whatever its τ_d
                    # and the sample period: ż = (e − z)/∞ = 0, so it can never overflow
                    tau_d=self.derivative_filter_s if (self.linear.kd > 0.0 or self.angular.kd > 0.0)
                    else math.inf,
                    aw_v=aw / self._tracking_time(self.linear),
                    aw_w=aw / self._tracking_time(self.angular))


@jit_inline
def pid_law(e_v, e_w, xc, cc, u_max):
    """Wheel commands ``(u_R, u_L)`` (unsaturated), then the four rates of ``xc[0:4]``.

    ``xc = (I_v, I_ω, z_v, z_ω, ...)`` (array or tuple). Scalars in, scalars out, so that a
    loop over runs vectorises.
    """
    d_v = (e_v - xc[2]) / cc.tau_d
    d_w = (e_w - xc[3]) / cc.tau_d
    u1 = cc.kp_v * e_v + xc[0] + cc.kd_v * d_v
    u2 = cc.kp_w * e_w + xc[1] + cc.kd_w * d_w
    u_r = 0.5 * (u1 + u2)
    u_l = 0.5 * (u1 - u2)
    u_rs = saturate(u_r, u_max)
    u_ls = saturate(u_l, u_max)
    return (u_r, u_l, cc.ki_v * e_v + cc.aw_v * ((u_rs + u_ls) - u1),
            cc.ki_w * e_w + cc.aw_w * ((u_rs - u_ls) - u2), d_v, d_w)


@jit_inline
def _pid_kernel_law(k, s, e_v, e_w, vc_dot, wc_dot, xc, pn, u_max):
    u_r, u_l, d0, d1, d2, d3 = pid_law(e_v, e_w, xc, k, u_max)
    return u_r, u_l, (d0, d1, d2, d3), math.nan, math.nan


@jit_inline
def _pid_kernel_init(k, e_v, e_w):
    """Integrators at 0, the derivative filters at the first error."""
    return 0.0, 0.0, e_v, e_w


PIDVelocity.law = _pid_kernel_law
PIDVelocity.init = _pid_kernel_init
register(PIDVelocity)
