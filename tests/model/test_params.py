"""RobotParams / MotorParams: derived values from Table A1 by hand, and validation."""

import dataclasses
import math
import re

import pytest

import ddmr
from ddmr.model import (DCMotors, IdealTorque, MotorParams, Payload, Plant, RobotParams,
                        effective_wheel_inertia_kgm2, generalized_inertias, plant_derivative)

# Table A1 of the paper, typed in by hand (SI units).
M_C, M_W, I_C, I_W, I_M, R, L, D = 0.65, 0.05, 0.001, 0.0005, 0.0012, 0.10, 0.275, 0.12

# Derived by hand (SPEC §1.2):
#   m   = 0.65 + 2*0.05                                   = 0.75
#   I   = 0.001 + 0.65*0.12^2 + 2*0.05*0.275^2 + 2*0.0012 = 0.001 + 0.00936 + 0.0075625 + 0.0024
#       = 0.0203225
#   M_v = 0.75 + 2*0.0005/0.1^2                           = 0.75 + 0.1 = 0.85
#   M_w = 0.0203225 + 2*0.275^2*0.0005/0.1^2              = 0.0203225 + 0.0075625 = 0.027885
M_HAND, I_HAND, MV_HAND, MW_HAND = 0.75, 0.0203225, 0.85, 0.027885

# The numbers above are exact decimals; the code computes them in binary floating point, so
# agreement to a relative 1e-12 (a few thousand ulps of headroom) is what "equal" means here.
REL = 1e-12


def test_table_a1_defaults():
    p = RobotParams()
    assert (p.chassis_mass_kg, p.wheel_mass_kg, p.chassis_inertia_kgm2, p.wheel_inertia_axle_kgm2,
            p.wheel_inertia_diameter_kgm2, p.wheel_radius_m, p.half_track_m,
            p.com_offset_m) == (M_C, M_W, I_C, I_W, I_M, R, L, D)


def test_derived_values_by_hand():
    p = RobotParams()
    # the formulas, evaluated here independently of the package
    m = M_C + 2 * M_W
    inertia = I_C + M_C * D ** 2 + 2 * M_W * L ** 2 + 2 * I_M
    m_v = m + 2 * I_W / R ** 2
    m_w = inertia + 2 * L ** 2 * I_W / R ** 2
    assert (m, inertia, m_v, m_w) == pytest.approx((M_HAND, I_HAND, MV_HAND, MW_HAND), rel=REL)
    assert p.total_mass_kg == pytest.approx(M_HAND, rel=REL)
    assert p.yaw_inertia_kgm2 == pytest.approx(I_HAND, rel=REL)
    assert generalized_inertias(p) == pytest.approx((MV_HAND, MW_HAND), rel=REL)
    # without a motor, or with a motor without rotor inertia, I_w is the wheel's own
    assert effective_wheel_inertia_kgm2(p) == I_W
    assert effective_wheel_inertia_kgm2(p, MotorParams()) == I_W
    assert generalized_inertias(p, MotorParams()) == pytest.approx((MV_HAND, MW_HAND), rel=REL)


def test_negative_com_offset_enters_as_d_squared():
    p = RobotParams(com_offset_m=-D)
    assert p.yaw_inertia_kgm2 == pytest.approx(I_HAND, rel=REL)


@pytest.mark.parametrize("payload_kg", [0.0, 0.3, 1.0])
@pytest.mark.parametrize("d", [0.12, 0.0, -0.05])
def test_with_payload_adds_mass_and_m_p_d_squared(payload_kg, d):
    base = RobotParams(com_offset_m=d)
    loaded = base.with_payload(payload_kg)
    assert loaded.chassis_mass_kg == pytest.approx(M_C + payload_kg, rel=REL)
    assert loaded.total_mass_kg == pytest.approx(M_HAND + payload_kg, rel=REL)
    # a point mass at the chassis' CoM adds m_p d^2 about C and nothing else
    assert loaded.yaw_inertia_kgm2 - base.yaw_inertia_kgm2 == pytest.approx(payload_kg * d ** 2,
                                                                             rel=1e-9, abs=1e-15)
    mv0, mw0 = generalized_inertias(base)
    mv1, mw1 = generalized_inertias(loaded)
    assert mv1 - mv0 == pytest.approx(payload_kg, rel=1e-9, abs=1e-15)
    assert mw1 - mw0 == pytest.approx(payload_kg * d ** 2, rel=1e-9, abs=1e-15)
    # everything else is untouched
    for f in ("wheel_mass_kg", "chassis_inertia_kgm2", "wheel_inertia_axle_kgm2",
              "wheel_inertia_diameter_kgm2", "wheel_radius_m", "half_track_m", "com_offset_m"):
        assert getattr(loaded, f) == getattr(base, f)


def test_plant_with_payload():
    p = Plant().with_payload(1.0)
    assert p.robot.chassis_mass_kg == pytest.approx(1.65, rel=REL)
    assert p.actuator == Plant().actuator


@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf])
def test_with_payload_rejects_bad_mass(bad):
    with pytest.raises(ValueError, match="mass_kg"):
        RobotParams().with_payload(bad)


# ---------------------------------------------------------------- validation --------------

ROBOT_POSITIVE = ("chassis_mass_kg", "wheel_radius_m", "half_track_m")
ROBOT_NONNEG = ("wheel_mass_kg", "chassis_inertia_kgm2", "wheel_inertia_axle_kgm2",
                "wheel_inertia_diameter_kgm2")
MOTOR_POSITIVE = ("armature_resistance_ohm", "armature_inductance_h", "torque_constant_nm_a",
                  "back_emf_constant_v_s_rad", "gear_ratio", "supply_voltage_v", "gear_efficiency")
MOTOR_NONNEG = ("viscous_friction_nm_s_rad", "rotor_inertia_kgm2")


def _bad_values(kind):
    values = [math.nan, math.inf, -math.inf, -1.0]
    if kind == "positive":
        values.append(0.0)
    return values


def _cases(cls, positive, nonneg, anysign=()):
    cases = []
    for f in positive:
        cases += [(cls, f, v, ValueError) for v in _bad_values("positive")]
    for f in nonneg:
        cases += [(cls, f, v, ValueError) for v in _bad_values("nonneg")]
    for f in anysign:
        cases += [(cls, f, v, ValueError) for v in (math.nan, math.inf, -math.inf)]
    for f in positive + nonneg + anysign:
        cases += [(cls, f, True, TypeError), (cls, f, "0.1", TypeError), (cls, f, None, TypeError)]
    return cases


CASES = (_cases(RobotParams, ROBOT_POSITIVE, ROBOT_NONNEG, ("com_offset_m",))
         + _cases(MotorParams, MOTOR_POSITIVE, MOTOR_NONNEG))


@pytest.mark.parametrize("cls, field, value, exc", CASES,
                         ids=[f"{c.__name__}.{f}={v!r}" for c, f, v, _ in CASES])
def test_invalid_field_raises_naming_it(cls, field, value, exc):
    with pytest.raises(exc, match=re.escape(f"`{field}`")):
        cls(**{field: value})


@pytest.mark.parametrize("cls, fields", [(RobotParams, ROBOT_NONNEG), (MotorParams, MOTOR_NONNEG)])
def test_zero_allowed_where_nonnegative(cls, fields):
    for f in fields:
        cls(**{f: 0.0})            # must not raise


def test_gear_efficiency_upper_bound():
    MotorParams(gear_efficiency=1.0)
    MotorParams(gear_efficiency=0.5)
    with pytest.raises(ValueError, match="`gear_efficiency`"):
        MotorParams(gear_efficiency=1.0 + 1e-9)


def test_integers_accepted():
    assert RobotParams(wheel_radius_m=1).wheel_radius_m == 1
    assert MotorParams(gear_ratio=30).gear_ratio == 30


def test_params_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        RobotParams().wheel_radius_m = 1.0          # type: ignore[misc]


def test_payload_ideal_torque_and_plant_validation():
    with pytest.raises(ValueError, match="`mass_kg`"):
        Payload(mass_kg=-0.1)
    with pytest.raises(ValueError, match="`time_s`"):
        Payload(time_s=math.nan)
    with pytest.raises(ValueError, match="`torque_limit_nm`"):
        IdealTorque(torque_limit_nm=0.0)
    with pytest.raises(TypeError, match="`robot`"):
        Plant(robot=MotorParams())
    with pytest.raises(TypeError, match="`actuator`"):
        Plant(actuator=MotorParams())


def test_stall_torque_by_hand():
    # eta N K_t U_max / R_a = 1 * 30 * 0.0116 * 12 / 2.2 = 1.898181... N m
    assert MotorParams().stall_torque_nm == pytest.approx(30 * 0.0116 * 12 / 2.2, rel=REL)
    assert MotorParams(gear_efficiency=0.8).stall_torque_nm == pytest.approx(
        0.8 * 30 * 0.0116 * 12 / 2.2, rel=REL)


# ---------------------------------------------------------------- rotor inertia -----------

@pytest.mark.parametrize("j_m, n", [(1e-6, 30.0), (4e-6, 50.0)])
def test_rotor_inertia_adds_n_squared_j_m_to_wheel_inertia(j_m, n):
    motor = MotorParams(rotor_inertia_kgm2=j_m, gear_ratio=n)
    i_w = I_W + n ** 2 * j_m                       # e.g. 0.0005 + 900e-6 = 0.0014 kg m^2
    m_v = M_HAND + 2 * i_w / R ** 2                # e.g. 0.75 + 0.28 = 1.03 kg
    m_w = I_HAND + 2 * L ** 2 * i_w / R ** 2       # e.g. 0.0203225 + 0.021175 = 0.0414975
    robot = RobotParams()
    assert effective_wheel_inertia_kgm2(robot, motor) == pytest.approx(i_w, rel=REL)
    assert generalized_inertias(robot, motor) == pytest.approx((m_v, m_w), rel=REL)

    # ... and the plant really uses it: with ω = 0 and equal currents i,
    # v̇ = 2 N K_t i / (R M_v); with opposite currents ±i and v = 0, ω̇ = 2 L N K_t i / (R M_ω).
    plant = Plant(actuator=DCMotors(motor=motor))
    i = 1.7
    tau = n * 0.0116 * i
    sd = plant_derivative([0, 0, 0, 0.0, 0.0, i, i], [0.0, 0.0], plant)
    assert sd[3] == pytest.approx(2 * tau / (R * m_v), rel=REL)
    assert sd[4] == 0.0
    sd = plant_derivative([0, 0, 0, 0.0, 0.0, i, -i], [0.0, 0.0], plant)
    assert sd[4] == pytest.approx(2 * L * tau / (R * m_w), rel=REL)
    assert sd[3] == 0.0


def test_motor_note_labels_the_assumption():
    assert "ASSUMED" in ddmr.model.MOTOR_ASSUMPTION_NOTE
    # the defaults the note states are the defaults
    m = MotorParams()
    assert (m.armature_resistance_ohm, m.armature_inductance_h, m.torque_constant_nm_a,
            m.back_emf_constant_v_s_rad, m.gear_ratio, m.supply_voltage_v) == (
        2.2, 2.0e-3, 0.0116, 0.0116, 30.0, 12.0)
