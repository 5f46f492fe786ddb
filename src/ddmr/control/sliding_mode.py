"""Sliding-mode velocity loop (paper §8, Eqs 30-35; SPEC §3.3).

Per channel (``v`` and ``ω``) the sliding variable is ``σ = α z + ż`` where ``z`` is the
tracking error ``e = v_c − v`` taken so that ``σ`` has relative degree one in the input:

* ``input_level="torque"`` (default): the law commands wheel torques, in which the
  velocity has relative degree 1, so ``z = ∫e`` and ``σ = α ∫e + e``. With DC motors the
  torques become armature voltages through the nominal motor, ``u_j = R_a τ_j/(η N K_t)
  + K_b N ω_j`` (the 0.9 ms inductance neglected).
* ``input_level="voltage"`` (DC motors only): the law commands voltages, in which the
  velocity has relative degree 2, so ``z = e`` and ``σ = α e + ė``: the paper's
  ``σ = G ΔX`` on ``X = (v, ω, v̇, ω̇)``. Beware: with the paper's Γ = 55 the reaching
  time ``|σ(0)|/Γ`` is over 100 s for the paper's experiment (``docs/sliding_mode.md``).

The control is::

    u = û_eq + (GB)⁻¹ Γ sw(σ),        τ_f dû_eq/dt + û_eq = u_eq        (Eq 34)

where ``u_eq`` makes ``σ̇ = 0`` on the NOMINAL model (it never knows a payload), ``GB``
is the nominal input gain, and ``sw`` is ``sgn`` or, with a boundary layer ``φ``,
``sat(σ/φ)``. ``u = (u_1, u_2)`` are the common-mode and differential commands, as for
the PID. The derivation of ``u_eq`` and ``GB`` is in ``docs/sliding_mode.md``.

Choices the paper leaves open, each a parameter: ``τ_f`` (``equivalent_filter_s``); the
input level (``input_level``); at the voltage level, how ``ė`` is obtained
(``error_rate``: ``"model"``, from the measured state through the nominal model and the
exact derivative of the kinematic commands, or ``"filter"``, a dirty derivative of
``e``) and ``v̈_c, ω̈_c``, which are neglected in ``u_eq`` (left to the switching term).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

from .._jit import jit_inline
from ..model.dynamics import body_accelerations
from ..model.kinematics import wheel_speeds
from ..model.plant import ACTUATOR_DC, I_L, I_R, OMEGA, V, Plant
from .protocol import VelocityLoop, param, register

ERROR_RATES = ("model", "filter")
INPUT_LEVELS = ("torque", "voltage")


class SMCConsts(NamedTuple):
    """The sliding-mode loop's constants in the compiled law."""

    voltage_level: float    # 1: the law acts on voltages, 0: on torques
    alpha_v: float
    alpha_w: float
    gamma_v: float
    gamma_w: float
    tau_f: float            # equivalent-control filter [s]
    phi_v: float            # boundary layers (0: sgn)
    phi_w: float
    rate_filter: float      # 1: ė from the dirty derivative
    tau_e: float            # its time constant [s]


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class SlidingModeVelocity(VelocityLoop):
    """Sliding-mode control of ``(v, ω)``. Defaults: the paper's ``α`` and ``Γ`` (Table A2).

    Attributes
    ----------
    alpha_v, alpha_w : float
        ``α_1, α_2`` [1/s], > 0: slope of the sliding surfaces.
    gamma_v, gamma_w : float
        ``Γ_1, Γ_2``, >= 0: switching gains, the reaching rate of ``σ`` ([m/s²] and
        [rad/s²] at the torque level, [m/s³] and [rad/s³] at the voltage level).
    input_level : {"torque", "voltage"}
        Where the law acts (see the module docstring).
    equivalent_filter_s : float
        ``τ_f`` [s], > 0: low-pass filter on the equivalent control (Eq 34). Not in the
        paper; default 5 ms.
    boundary_layer_v, boundary_layer_w : float
        ``φ`` >= 0 (units of ``σ``): ``0`` uses ``sgn(σ)`` (the paper); ``> 0`` uses
        ``sat(σ/φ)``.
    error_rate : {"model", "filter"}
        How ``ė`` is obtained (see the module docstring).
    error_filter_s : float
        ``τ_e`` [s], > 0: time constant of the dirty derivative when ``error_rate="filter"``.
    """

    alpha_v: float = param(300.0, unit="1/s", symbol="α_1", gt=0.0, log=True,
                           description="sliding surface slope, v channel")
    alpha_w: float = param(300.0, unit="1/s", symbol="α_2", gt=0.0, log=True,
                           description="sliding surface slope, omega channel")
    gamma_v: float = param(55.0, unit="m/s^2 (torque level) or m/s^3 (voltage level)", symbol="Γ_1", ge=0.0,
                           description="switching gain, v channel")
    gamma_w: float = param(55.0, unit="rad/s^2 (torque level) or rad/s^3 (voltage level)", symbol="Γ_2", ge=0.0,
                           description="switching gain, omega channel")
    input_level: str = param("torque", choices=INPUT_LEVELS, description="where the law acts")
    equivalent_filter_s: float = param(0.005, unit="s", symbol="τ_f", gt=0.0,
                                       description="low-pass on the equivalent control (Eq 34)")
    boundary_layer_v: float = param(0.0, unit="units of sigma", symbol="φ_1", ge=0.0,
                                    description="v channel: 0 = sgn, > 0 = sat(sigma/phi)")
    boundary_layer_w: float = param(0.0, unit="units of sigma", symbol="φ_2", ge=0.0,
                                    description="omega channel: 0 = sgn, > 0 = sat(sigma/phi)")
    error_rate: str = param("model", choices=ERROR_RATES, description="how e-dot is obtained (voltage level)")
    error_filter_s: float = param(0.002, unit="s", symbol="τ_e", gt=0.0,
                                  description="dirty-derivative time constant")
    name = "smc"
    title = "SMC"
    summary = "Sliding-mode velocity loop (paper §8; docs/sliding_mode.md)"
    state = ("u_eq_1", "u_eq_2", "int_e_v", "int_e_w", "e_v_filtered", "e_w_filtered")
    Consts = SMCConsts
    builtin = True

    def check_plant(self, nominal: Plant) -> None:
        if self.input_level == "voltage" and not nominal.is_dc:
            raise ValueError("`input_level`='voltage' needs DC motors; the plant has ideal torque drives.")

    def sample_period_limit_s(self, *, named: bool = False):
        taus = [(self.equivalent_filter_s, "equivalent_filter_s")]
        if self.error_rate == "filter" and self.input_level == "voltage":
            taus.append((self.error_filter_s, "error_filter_s"))
        best = min(taus, key=lambda pair: pair[0])
        return best if named else best[0]

    @classmethod
    def retune_hints(cls) -> tuple[str, str]:
        return ("controller.smc.alpha_v, alpha_w, gamma_v, gamma_w",
                "lower controller.smc.gamma_v, gamma_w or add a boundary layer (controller.smc.boundary_layer_v, "
                "boundary_layer_w; docs/gains.md)")

    def kernel_values(self, nominal: Plant) -> dict[str, float]:
        return dict(voltage_level=1.0 if self.input_level == "voltage" else 0.0, alpha_v=self.alpha_v,
                    alpha_w=self.alpha_w, gamma_v=self.gamma_v, gamma_w=self.gamma_w,
                    tau_f=self.equivalent_filter_s, phi_v=self.boundary_layer_v,
                    phi_w=self.boundary_layer_w, rate_filter=1.0 if self.error_rate == "filter" else 0.0,
                    tau_e=self.error_filter_s)


@jit_inline
def _switch(sigma, phi):
    if phi > 0.0:
        r = sigma / phi
        return 1.0 if r > 1.0 else (-1.0 if r < -1.0 else r)
    return 1.0 if sigma > 0.0 else (-1.0 if sigma < 0.0 else 0.0)


@jit_inline
def torque_level_model(v, w, pn):
    """Nominal ``(f_v, f_ω, b_v, b_ω)`` with ``v̇ = f_v + b_v u_1``, ``ω̇ = f_ω + b_ω u_2``,
    ``u = (τ_R + τ_L, τ_R − τ_L)`` [N m] (``docs/sliding_mode.md``)."""
    w_r, w_l = wheel_speeds(v, w, pn.R, pn.L)
    f_v, f_w = body_accelerations(v, w, -pn.b * w_r, -pn.b * w_l, pn)
    return f_v, f_w, 1.0 / (pn.R * pn.M_v), pn.L / (pn.R * pn.M_w)


@jit_inline
def torque_commands(u1, u2, s, pn):
    """The wheel commands ``(u_R, u_L)`` that give the common-mode and differential wheel
    torques ``u = (τ_R + τ_L, τ_R − τ_L)`` [N m] on the nominal model: the torques
    themselves with ideal drives; with DC motors the armature voltages at steady current
    through the nominal motor, ``u_j = R_a τ_j / k_τ + k_emf ω_j`` (``L_a`` neglected), at the
    measured wheel speeds of ``s``."""
    u_r = 0.5 * (u1 + u2)
    u_l = 0.5 * (u1 - u2)
    if pn.actuator == ACTUATOR_DC:
        w_r, w_l = wheel_speeds(s[V], s[OMEGA], pn.R, pn.L)
        u_r = pn.R_a * u_r / pn.k_tau + pn.k_emf * w_r
        u_l = pn.R_a * u_l / pn.k_tau + pn.k_emf * w_l
    return u_r, u_l


@jit_inline
def voltage_level_model(s, pn):
    """Nominal ``(v̇, ω̇, f_v, f_ω, b_v, b_ω)`` with ``v̈ = f_v + b_v u_1``, ``ω̈ = f_ω + b_ω u_2``,
    ``u = (u_R + u_L, u_R − u_L)`` [V], from the measured state with currents
    (``docs/sliding_mode.md``)."""
    v, w = s[V], s[OMEGA]
    w_r, w_l = wheel_speeds(v, w, pn.R, pn.L)
    vd, wd = body_accelerations(v, w, pn.k_tau * s[I_R] - pn.b * w_r,
                                pn.k_tau * s[I_L] - pn.b * w_l, pn)
    di_sum = (-pn.R_a * (s[I_R] + s[I_L]) - pn.k_emf * (w_r + w_l)) / pn.L_a
    di_dif = (-pn.R_a * (s[I_R] - s[I_L]) - pn.k_emf * (w_r - w_l)) / pn.L_a
    f_v = (2.0 * pn.m_c_d * w * wd + pn.k_tau * di_sum / pn.R
           - 2.0 * pn.b * vd / (pn.R * pn.R)) / pn.M_v
    f_w = (-pn.m_c_d * (wd * v + w * vd)
           + pn.L / pn.R * (pn.k_tau * di_dif - 2.0 * pn.b * pn.L * wd / pn.R)) / pn.M_w
    return vd, wd, f_v, f_w, pn.k_tau / (pn.R * pn.M_v * pn.L_a), pn.L * pn.k_tau / (pn.R * pn.M_w * pn.L_a)


@jit_inline
def smc_law(s, e_v, e_w, vc_dot, wc_dot, xc, cc, pn):
    """Wheel commands ``(u_R, u_L)``, then the six rates of ``xc[0:6]``, then ``σ_1, σ_2``.

    ``xc = (û_eq1, û_eq2, ∫e_v, ∫e_ω, ẽ_v, ẽ_ω)`` (``ẽ``: filtered errors for ``"filter"``);
    ``s`` and ``xc`` are arrays or tuples. Scalars in, scalars out, so that a loop over
    runs vectorises.
    """
    d4 = (e_v - xc[4]) / cc.tau_e
    d5 = (e_w - xc[5]) / cc.tau_e
    if cc.voltage_level > 0.0:           # σ = α e + ė; σ̇ = α ė + (v̈_c ≈ 0) − f − b u
        vd, wd, f_v, f_w, b_v, b_w = voltage_level_model(s, pn)
        if cc.rate_filter > 0.0:
            ed_v = d4
            ed_w = d5
        else:
            ed_v = vc_dot - vd
            ed_w = wc_dot - wd
        s_v = cc.alpha_v * e_v + ed_v
        s_w = cc.alpha_w * e_w + ed_w
        ueq1 = (cc.alpha_v * ed_v - f_v) / b_v
        ueq2 = (cc.alpha_w * ed_w - f_w) / b_w
    else:                                # σ = α ∫e + e; σ̇ = α e + v̇_c − f − b u
        f_v, f_w, b_v, b_w = torque_level_model(s[V], s[OMEGA], pn)
        s_v = cc.alpha_v * xc[2] + e_v
        s_w = cc.alpha_w * xc[3] + e_w
        ueq1 = (cc.alpha_v * e_v + vc_dot - f_v) / b_v
        ueq2 = (cc.alpha_w * e_w + wc_dot - f_w) / b_w
    u1 = xc[0] + cc.gamma_v / b_v * _switch(s_v, cc.phi_v)
    u2 = xc[1] + cc.gamma_w / b_w * _switch(s_w, cc.phi_w)
    if cc.voltage_level > 0.0:           # u is the voltages already
        u_r = 0.5 * (u1 + u2)
        u_l = 0.5 * (u1 - u2)
    else:
        u_r, u_l = torque_commands(u1, u2, s, pn)
    return u_r, u_l, (ueq1 - xc[0]) / cc.tau_f, (ueq2 - xc[1]) / cc.tau_f, e_v, e_w, d4, d5, s_v, s_w


@jit_inline
def _smc_kernel_law(k, s, e_v, e_w, vc_dot, wc_dot, xc, pn, u_max):
    u_r, u_l, d0, d1, d2, d3, d4, d5, s_v, s_w = smc_law(s, e_v, e_w, vc_dot, wc_dot, xc, k, pn)
    return u_r, u_l, (d0, d1, d2, d3, d4, d5), s_v, s_w


@jit_inline
def _smc_kernel_init(k, e_v, e_w):
    """``û_eq`` and the integrals at 0, the error filters at the first error."""
    return 0.0, 0.0, 0.0, 0.0, e_v, e_w


SlidingModeVelocity.law = _smc_kernel_law
SlidingModeVelocity.init = _smc_kernel_init
register(SlidingModeVelocity)
