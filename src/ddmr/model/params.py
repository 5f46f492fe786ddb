"""Physical parameters of the robot (paper Table A1) and of its DC motors.

All values are SI. The robot defaults are Table A1 of Yiğit & Sezgin (2023). The paper
gives no motor data: the :class:`MotorParams` defaults are ASSUMPTIONS (loosely a
common 12 V, 30:1 gear motor, SPEC §1.4) and every output that uses them says so.
"""

from __future__ import annotations

import dataclasses
import math

from .._params import check_params, param

MOTOR_ASSUMPTION_NOTE = (
    "Motor parameters are ASSUMED (the paper gives none): R_a = 2.2 ohm, L_a = 2.0 mH, "
    "K_t = K_b = 0.0116, N = 30, U_max = 12 V (SPEC section 1.4)."
)


def check_number(obj, name: str, *, positive: bool = False, nonneg: bool = False,
                 upper: float | None = None, unit: str = "") -> None:
    value = getattr(obj, name)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"`{name}` must be a number{unit and f' [{unit}]'}, got {value!r}.")
    ok = math.isfinite(value)
    if positive:
        ok = ok and value > 0
        rule = "finite and > 0"
    elif nonneg:
        ok = ok and value >= 0
        rule = "finite and >= 0"
    else:
        rule = "finite"
    if upper is not None:
        ok = ok and value <= upper
        rule += f" and <= {upper}"
    if not ok:
        raise ValueError(f"`{name}` must be {rule}{unit and f' [{unit}]'}, got {value!r}.")


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class RobotParams:
    """Mass and geometry of a differential-drive robot (paper Table A1).

    Attributes
    ----------
    chassis_mass_kg : float
        ``m_c``, chassis mass [kg], > 0.
    wheel_mass_kg : float
        ``m_w``, mass of one driven wheel [kg], >= 0.
    chassis_inertia_kgm2 : float
        ``I_c``, chassis yaw inertia about its centre of mass [kg m^2], >= 0.
    wheel_inertia_axle_kgm2 : float
        ``I_w``, inertia of one wheel about its axle [kg m^2], >= 0.
    wheel_inertia_diameter_kgm2 : float
        ``I_m``, inertia of one wheel about a diameter [kg m^2], >= 0.
    wheel_radius_m : float
        ``R``, wheel radius [m], > 0.
    half_track_m : float
        ``L``, distance from the axle midpoint C to each wheel [m], > 0.
    com_offset_m : float
        ``d``, distance of the chassis' centre of mass ahead of C [m] (any sign).
    com_lateral_offset_m : float
        ``d_y``, distance of the chassis' centre of mass to the left of the robot's x axis [m]
        (any sign; default 0: on it, as the paper's model). It couples the two motions: the
        inertia matrix gains ``−m_c d_y`` off its diagonal (:mod:`ddmr.model.dynamics`).

    Examples
    --------
    >>> p = RobotParams()
    >>> round(p.total_mass_kg, 6), round(p.yaw_inertia_kgm2, 7)
    (0.75, 0.0203225)
    >>> p.with_payload(1.0).chassis_mass_kg
    1.65
    """

    chassis_mass_kg: float = param(0.65, unit="kg", symbol="m_c", gt=0.0, description="chassis mass")
    wheel_mass_kg: float = param(0.05, unit="kg", symbol="m_w", ge=0.0, description="mass of one driven wheel")
    chassis_inertia_kgm2: float = param(0.001, unit="kg m^2", symbol="I_c", ge=0.0,
                                        description="chassis yaw inertia about its centre of mass")
    wheel_inertia_axle_kgm2: float = param(0.0005, unit="kg m^2", symbol="I_w", ge=0.0,
                                           description="wheel inertia about its axle")
    wheel_inertia_diameter_kgm2: float = param(0.0012, unit="kg m^2", symbol="I_m", ge=0.0,
                                               description="wheel inertia about a diameter")
    wheel_radius_m: float = param(0.10, unit="m", symbol="R", gt=0.0, description="wheel radius")
    half_track_m: float = param(0.275, unit="m", symbol="L", gt=0.0,
                                description="distance from the axle midpoint to each wheel")
    com_offset_m: float = param(0.12, unit="m", symbol="d",
                                description="chassis centre of mass ahead of the axle midpoint")
    com_lateral_offset_m: float = param(0.0, unit="m", symbol="d_y",
                                        description="chassis centre of mass to the left of the robot's x axis")

    def __post_init__(self) -> None:
        check_params(self)

    @property
    def total_mass_kg(self) -> float:
        """``m = m_c + 2 m_w`` [kg]."""
        return self.chassis_mass_kg + 2.0 * self.wheel_mass_kg

    @property
    def yaw_inertia_kgm2(self) -> float:
        """``I = I_c + m_c (d² + d_y²) + 2 m_w L² + 2 I_m`` about C [kg m^2] (SPEC §1.2, erratum A.1)."""
        return (self.chassis_inertia_kgm2
                + self.chassis_mass_kg * (self.com_offset_m ** 2 + self.com_lateral_offset_m ** 2)
                + 2.0 * self.wheel_mass_kg * self.half_track_m ** 2
                + 2.0 * self.wheel_inertia_diameter_kgm2)

    def with_payload(self, mass_kg: float, offset_m: float = 0.0, lateral_offset_m: float = 0.0,
                     inertia_kgm2: float = 0.0) -> RobotParams:
        """The robot with a payload [kg] on the chassis, ``offset_m`` [m] ahead of its centre
        of mass and ``lateral_offset_m`` [m] to its left, with its own yaw inertia
        ``inertia_kgm2`` about its centre (0: a point mass).

        The payload joins the chassis: ``m_c' = m_c + m_p``, the centre of mass moves to
        ``(m_c r_c + m_p r_p) / m_c'`` and ``I_c`` gains the parallel-axis terms and the
        payload's own inertia. (A point payload at the centre of mass adds only ``m_p``.)
        """
        Payload(mass_kg=mass_kg, offset_m=offset_m, lateral_offset_m=lateral_offset_m,
                inertia_kgm2=inertia_kgm2)      # validates them
        if offset_m == 0.0 and lateral_offset_m == 0.0 and inertia_kgm2 == 0.0:
            return dataclasses.replace(self, chassis_mass_kg=self.chassis_mass_kg + mass_kg)
        m_c, d, dy = self.chassis_mass_kg, self.com_offset_m, self.com_lateral_offset_m
        m_new = m_c + mass_kg
        d_new = (m_c * d + mass_kg * (d + offset_m)) / m_new
        dy_new = (m_c * dy + mass_kg * (dy + lateral_offset_m)) / m_new
        i_c = (self.chassis_inertia_kgm2 + m_c * ((d - d_new) ** 2 + (dy - dy_new) ** 2)
               + mass_kg * ((d + offset_m - d_new) ** 2 + (dy + lateral_offset_m - dy_new) ** 2) + inertia_kgm2)
        return dataclasses.replace(self, chassis_mass_kg=m_new, com_offset_m=d_new, com_lateral_offset_m=dy_new,
                                   chassis_inertia_kgm2=i_c)


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class MotorParams:
    """Armature-controlled, geared DC motor (one per wheel), SPEC §1.3.

    The defaults are ASSUMPTIONS: the paper gives no motor data (SPEC §1.4).

    Attributes
    ----------
    armature_resistance_ohm : float
        ``R_a`` [ohm], > 0.
    armature_inductance_h : float
        ``L_a`` [H], > 0. ``L_a / R_a`` (0.9 ms by default) is the electrical time constant.
    torque_constant_nm_a : float
        ``K_t`` [N m/A], > 0.
    back_emf_constant_v_s_rad : float
        ``K_b`` [V s/rad], > 0.
    gear_ratio : float
        ``N`` (motor turns per wheel turn), > 0.
    supply_voltage_v : float
        ``U_max``: the armature voltage saturates at ``±U_max`` [V], > 0.
    gear_efficiency : float
        ``η`` in (0, 1]: wheel torque is ``η N K_t i``. Default 1 (off).
    viscous_friction_nm_s_rad : float
        ``b``: friction torque ``b ω_j`` at each wheel [N m s/rad], >= 0. Default 0 (off).
    rotor_inertia_kgm2 : float
        ``J_m``, rotor inertia [kg m^2], >= 0; adds ``N^2 J_m`` to ``I_w``. Default 0 (off).
    current_limit_a : float or None
        ``i_max``: the driver's current loop holds ``|i| <= i_max`` [A] (by lowering the
        voltage to ``K_b N ω ± R_a i_max``, :func:`ddmr.model.plant.driver_voltages`). Default
        None: no limit.
    """

    armature_resistance_ohm: float = param(2.2, unit="ohm", symbol="R_a", gt=0.0, description="")
    armature_inductance_h: float = param(2.0e-3, unit="H", symbol="L_a", gt=0.0, description="")
    torque_constant_nm_a: float = param(0.0116, unit="N m/A", symbol="K_t", gt=0.0, description="")
    back_emf_constant_v_s_rad: float = param(0.0116, unit="V s/rad", symbol="K_b", gt=0.0, description="")
    gear_ratio: float = param(30.0, symbol="N", gt=0.0, description="motor turns per wheel turn")
    supply_voltage_v: float = param(12.0, unit="V", symbol="U_max", gt=0.0, description="armature voltage limit")
    gear_efficiency: float = param(1.0, symbol="eta", gt=0.0, le=1.0, description="in (0, 1]")
    viscous_friction_nm_s_rad: float = param(0.0, unit="N m s/rad", symbol="b", ge=0.0,
                                             description="viscous friction at each wheel")
    rotor_inertia_kgm2: float = param(0.0, unit="kg m^2", symbol="J_m", ge=0.0,
                                      description="rotor inertia; adds N^2 J_m to I_w")
    current_limit_a: float | None = param(None, unit="A", symbol="i_max", gt=0.0,
                                          description="the driver's current limit; unset: none")

    def __post_init__(self) -> None:
        check_params(self)

    @property
    def stall_torque_nm(self) -> float:
        """Wheel torque at stall and full supply, ``η N K_t min(U_max / R_a, i_max)`` [N m]."""
        current = self.supply_voltage_v / self.armature_resistance_ohm
        if self.current_limit_a is not None:
            current = min(current, self.current_limit_a)
        return self.gear_efficiency * self.gear_ratio * self.torque_constant_nm_a * current


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class SupplyParams:
    """The supply behind the motor driver: a source of ``motors.supply_voltage_v`` behind an
    internal resistance, so that the bus sags under load (:func:`ddmr.model.plant.driver_voltages`).

    Attributes
    ----------
    internal_resistance_ohm : float
        ``R_s`` [ohm], >= 0 (default 0: a stiff supply).
    regeneration : bool
        Whether the driver returns the energy the motors feed back to the supply (default
        True); without, it dissipates it (a braking resistor), counted as ``brake_energy``.
    """

    internal_resistance_ohm: float = param(0.0, unit="ohm", symbol="R_s", ge=0.0,
                                           description="internal resistance of the supply")
    regeneration: bool = param(True, description="the driver returns fed-back energy to the supply "
                                                 "(false: it dissipates it)")

    def __post_init__(self) -> None:
        check_params(self)


#: ``(field, symbol, unit)`` of each :class:`MotorParams` field, in the order notes state them.
MOTOR_SYMBOLS = (("armature_resistance_ohm", "R_a", "ohm"), ("armature_inductance_h", "L_a", "H"),
                 ("torque_constant_nm_a", "K_t", "N m/A"), ("back_emf_constant_v_s_rad", "K_b", "V s/rad"),
                 ("gear_ratio", "N", ""), ("gear_efficiency", "eta", ""), ("supply_voltage_v", "U_max", "V"),
                 ("viscous_friction_nm_s_rad", "b", "N m s/rad"), ("rotor_inertia_kgm2", "J_m", "kg m^2"))


def _motor_value(field: str, value: float, *, short: bool) -> str:
    symbol, unit = next((s, u) for f, s, u in MOTOR_SYMBOLS if f == field)
    if field == "armature_inductance_h":
        value, unit = value * 1e3, "mH"
    if short and unit not in ("ohm", "mH", "V"):
        unit = ""
    return f"{symbol}{' ' if short else ' = '}{value:g}{(' ' + unit) if unit else ''}"


def describe_motor(values: dict, fields=None, *, short: bool = False) -> str:
    """``values``' motor parameters (``fields``, default all) as ``R_a = 2.2 ohm, L_a = 2 mH, …``
    (``short``: ``R_a 2.2 ohm, L_a 2 mH, K_t 0.0116, …``).

    >>> describe_motor(dataclasses.asdict(MotorParams()), ["armature_inductance_h", "gear_ratio"])
    'L_a = 2 mH, N = 30'
    """
    names = [f for f, _, _ in MOTOR_SYMBOLS if fields is None or f in set(fields)]
    return ", ".join(_motor_value(f, values[f], short=short) for f in names)


def motor_note(values: dict, assumed=(), *, factors: dict | None = None, short: bool = False) -> str:
    """One sentence stating the motor parameters a run used and where they came from.

    ``values``: every :class:`MotorParams` field and its value; ``assumed``: the fields the
    scenario did not set (ddmr's defaults, which are assumptions: SPEC §1.4); ``factors``:
    the model mismatch's factor of each field that differs from 1 (the real plant's value
    is ``factor × value``). ``short``: the compact form for figure footers.

    >>> motor_note(dataclasses.asdict(MotorParams(supply_voltage_v=24.0)),
    ...            assumed=["gear_efficiency", "viscous_friction_nm_s_rad", "rotor_inertia_kgm2"], short=True)
    'Motors: R_a 2.2 ohm, L_a 2 mH, K_t 0.0116, K_b 0.0116, N 30, U_max 24 V (scenario); ASSUMED (not set): eta 1, b 0, J_m 0.'
    """
    fields = [f for f, _, _ in MOTOR_SYMBOLS]
    given = [f for f in fields if f not in set(assumed)]
    guessed = [f for f in fields if f in set(assumed)]
    defaults = dataclasses.asdict(MotorParams())
    text = lambda names: describe_motor(values, names, short=short)  # noqa: E731
    if not given:
        note = (f"Motors: {text(guessed)}, ASSUMED (not set; ddmr's defaults: the paper gives no motor data)"
                if short else
                f"Motor parameters are ASSUMED (none set in the scenario; ddmr's defaults, SPEC section 1.4: "
                f"the paper gives no motor data): {text(guessed)}")
    else:
        as_defaults = all(values[f] == defaults[f] for f in given)
        if short:
            note = f"Motors: {text(given)} ({'scenario = ddmr ASSUMED defaults' if as_defaults else 'scenario'})"
            if guessed:
                note += f"; ASSUMED (not set): {text(guessed)}"
        else:
            note = f"Motor parameters used: {text(given)}, as set in the scenario"
            if as_defaults:
                note += (" (ddmr's default motor, itself an ASSUMPTION: SPEC section 1.4; "
                         "the paper gives no motor data)")
            if guessed:
                note += f"; not set, so ddmr's ASSUMED defaults: {text(guessed)}"
    if factors:
        shown = ", ".join(f"{next(s for f2, s, _ in MOTOR_SYMBOLS if f2 == f)} x{factors[f]:g}"
                          for f in fields if f in factors)
        note += f"; the real plant scales {shown} (disturbances.mismatch)"
    return note + "."


LANDINGS = ("with_robot", "at_rest")


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class Payload:
    """A point mass put on the chassis at ``time_s``; the controller is not told.

    ``offset_m`` places it that far ahead of the chassis' centre of mass (along the robot's
    x axis; default 0, at the centre of mass), ``lateral_offset_m`` that far to its left;
    ``inertia_kgm2`` is its own yaw inertia about its centre (default 0: a point mass; a
    box of footprint ``l × w`` has ``m (l² + w²) / 12``).

    ``landing`` says how it arrives:

    - ``"with_robot"`` (default, the paper's Simulink model, which switches the mass): the
      payload moves with the robot as it lands, so ``v`` and ``ω`` are continuous;
    - ``"at_rest"``: it is dropped from rest, an inelastic impact. The ground's impulses
      act along the constraints (no lateral slip, rolling), so they do no work along the
      body velocities, and the motors' torques are finite: the generalized momenta
      ``p = M q̇`` (``q̇ = (v, ω)``) of robot and payload together are conserved, the
      payload's own being 0, so ``q̇⁺ = M'⁻¹ M q̇⁻``, primes after the landing. With the
      centre of mass on the x axis the inertia matrix ``M`` is diagonal (SPEC §1.2), so
      ``v⁺ = (M_v / M_v') v⁻`` and ``ω⁺ = (M_ω / M_ω') ω⁻``; a payload to one side couples
      them (:func:`ddmr.model.dynamics.inertia_matrix`).
    """

    mass_kg: float = 1.0
    time_s: float = 5.0
    offset_m: float = 0.0
    landing: str = "with_robot"
    lateral_offset_m: float = 0.0
    inertia_kgm2: float = 0.0

    def __post_init__(self) -> None:
        check_number(self, "mass_kg", nonneg=True, unit="kg")
        check_number(self, "time_s", nonneg=True, unit="s")
        check_number(self, "offset_m", unit="m")
        check_number(self, "lateral_offset_m", unit="m")
        check_number(self, "inertia_kgm2", nonneg=True, unit="kg m^2")
        if self.landing not in LANDINGS:
            raise ValueError(f"`landing` must be one of {LANDINGS}, got {self.landing!r}.")
