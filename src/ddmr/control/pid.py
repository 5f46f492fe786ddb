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

from .._jit import jit_inline
from ..model.motor import saturate
from ..model.params import _check
from ..model.plant import Plant
from .base import VelocityLoop


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class PIDGains:
    """Gains of one channel: ``kp`` [cmd per m/s or rad/s], ``ki`` [.. /s], ``kd`` [.. s], all >= 0."""

    kp: float
    ki: float = 0.0
    kd: float = 0.0

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd"):
            _check(self, name, nonneg=True)


PAPER_PID = PIDGains(kp=95.0, ki=65.0, kd=2.55)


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
    derivative_filter_s: float = 0.005
    anti_windup: bool = True
    tracking_time_s: float | None = None
    name = "pid"

    def __post_init__(self) -> None:
        for name in ("linear", "angular"):
            if not isinstance(getattr(self, name), PIDGains):
                raise TypeError(f"`{name}` must be PIDGains, got {getattr(self, name)!r}.")
        _check(self, "derivative_filter_s", positive=True, unit="s")
        if self.tracking_time_s is not None:
            _check(self, "tracking_time_s", positive=True, unit="s")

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

    def kernel_params(self, nominal: Plant) -> dict[str, float]:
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
    """Wheel commands ``(u_R, u_L)`` (unsaturated), then the six rates of ``xc[0:6]``.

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
            cc.ki_w * e_w + cc.aw_w * ((u_rs - u_ls) - u2), d_v, d_w, 0.0, 0.0)
