"""Reduced Lagrange dynamics (SPEC §1.2): conservation law, closed forms, symmetry.

The generalized inertias are typed in by hand from Table A1 (see tests/model/test_params.py):
  d = 0.12 (default): M_v = 0.85 kg, M_ω = 0.027885 kg m^2
  d = 0:              M_v = 0.85 kg, M_ω = 0.027885 - 0.65*0.12^2 = 0.018525 kg m^2
"""

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import ddmr
from ddmr.model import DCMotors, IdealTorque, Plant, RobotParams, kinetic_energy_j, plant_derivative

R, L, M_C = 0.10, 0.275, 0.65
MV = 0.85
MW_D = 0.027885          # d = 0.12
MW_0 = 0.018525          # d = 0

ROBOT_D0 = dataclasses.replace(RobotParams(), com_offset_m=0.0)


def torque_plant(robot=RobotParams(), limit=1.9):
    return Plant(robot=robot, actuator=IdealTorque(torque_limit_nm=limit))


def energy(v, w, m_w):
    return 0.5 * MV * v ** 2 + 0.5 * m_w * w ** 2


# ------------------------------------------------------------------ conservation ----------

@pytest.mark.parametrize("d", [0.12, -0.3, 0.5])
def test_energy_conserved_with_zero_torque_scipy(d):
    """With τ = 0 the m_c d terms exchange energy between v and ω but do no work."""
    robot = dataclasses.replace(RobotParams(), com_offset_m=d)
    plant = torque_plant(robot)
    m_w = robot.yaw_inertia_kgm2 + 2 * L ** 2 * 0.0005 / R ** 2
    s0 = [0.0, 0.0, 0.0, 0.2, 4.0]
    sol = solve_ivp(lambda t, s: plant_derivative(s, [0.0, 0.0], plant), (0.0, 3.0), s0,
                    method="DOP853", rtol=1e-12, atol=1e-14, t_eval=np.linspace(0, 3, 301))
    v, w = sol.y[3], sol.y[4]
    e = energy(v, w, m_w)
    # the exchange is large (the test is not vacuous): v moves by more than 0.1 m/s
    assert np.ptp(v) > 0.1
    # rtol = 1e-12: measured drift of E is 3e-13 to 5e-13 relative; 1e-9 is a margin for
    # other platforms' rounding, yet 8 orders below the fraction of E that is exchanged.
    assert np.max(np.abs(e / e[0] - 1.0)) < 1e-9
    # the package's own energy helper agrees with the hand formula
    assert kinetic_energy_j(v, w, robot) == pytest.approx(e, rel=1e-12)


def _spin_then_coast(robot, tau=0.05, t_spin=0.4, t_coast=2.0, n=241, max_step_s=2.5e-4):
    """Replay: ±tau for t_spin s (spins up ω, and through m_c d ω², v), then zero torque."""
    t = np.concatenate([[0.0], t_spin + np.linspace(0.0, t_coast, n)])
    u = np.zeros((t.size, 2))
    u[0] = [tau, -tau]
    return t, ddmr.replay(torque_plant(robot), t, u, max_step_s=max_step_s)


def test_energy_conserved_with_zero_torque_replay():
    t, s = _spin_then_coast(RobotParams())
    e = energy(s[1:, 3], s[1:, 4], MW_D)
    assert np.ptp(s[1:, 3]) > 0.1 and np.ptp(s[1:, 4]) > 1.0      # a real exchange happens
    # RK4 with h = 0.25 ms on dynamics whose rate is k ≈ 2 1/s: the truncation error is
    # ~ (k h)^4 ~ 1e-14 over the run; measured 1.3e-14. 1e-11 leaves margin for rounding.
    assert np.max(np.abs(e / e[0] - 1.0)) < 1e-11


@pytest.mark.parametrize("d", [0.12, -0.12])
def test_coast_matches_closed_form(d):
    """Zero-torque motion in closed form.

    With c = m_c d, E conserved, u = √M_v v = √(2E) sin φ, √M_ω ω = √(2E) cos φ:
    d(sin φ)/dt = k cos² φ with k = c √(2E) / (√M_v M_ω), so
        v(t) = √(2E/M_v) tanh(k t + C),  ω(t) = ±√(2E/M_ω) sech(k t + C),
        θ(t) = θ_0 ± √(2E/M_ω)/k [gd(k t + C) − gd(C)],   gd(z) = atan(sinh z),
    C = atanh(v_0 / √(2E/M_v)). (The robot turns its spin into forward speed.)
    """
    robot = dataclasses.replace(RobotParams(), com_offset_m=d)
    t, s = _spin_then_coast(robot)
    tc = t[1:] - t[1]
    v0, w0, th0 = s[1, 3], s[1, 4], s[1, 2]
    c = M_C * d
    e = energy(v0, w0, MW_D)
    vmax, wmax = math.sqrt(2 * e / MV), math.sqrt(2 * e / MW_D)
    k = c * math.sqrt(2 * e) / (math.sqrt(MV) * MW_D)
    cc = math.atanh(v0 / vmax)
    z = k * tc + cc
    v_cf = vmax * np.tanh(z)
    w_cf = math.copysign(wmax, w0) / np.cosh(z)
    th_cf = th0 + math.copysign(wmax, w0) / k * (np.arctan(np.sinh(z)) - math.atan(math.sinh(cc)))
    # RK4 at 0.25 ms against the closed form: measured 4e-15 (v), 6e-15 (ω), 9e-15 (θ);
    # 1e-9 (m/s, rad/s, rad) is still 8 orders below the signals (~1) and their change.
    assert np.max(np.abs(s[1:, 3] - v_cf)) < 1e-9
    assert np.max(np.abs(s[1:, 4] - w_cf)) < 1e-9
    assert np.max(np.abs(s[1:, 2] - th_cf)) < 1e-9
    # sanity: the closed form predicts a large change, so agreement means something
    assert abs(v_cf[-1] - v_cf[0]) > 0.1


# ------------------------------------------------------------------ closed forms ----------

def _replay_const(plant, tau_r, tau_l, t_end=1.0, n=101):
    t = np.linspace(0.0, t_end, n)
    u = np.tile([tau_r, tau_l], (n, 1))
    return t, ddmr.replay(plant, t, u)


@pytest.mark.parametrize("tau_r, tau_l", [(0.1, 0.1), (0.3, 0.1), (-0.2, 0.05)])
def test_constant_torques_closed_form_d0(tau_r, tau_l):
    """Equal torques, d = 0: v = (τ_R+τ_L)/(R M_v) t, x = ½ a t², y = θ = ω = 0.

    Only the equal case is a straight line; the unequal rows are here to check that v
    depends on the sum alone (with d = 0, v̇ = (τ_R+τ_L)/(R M_v) whatever ω does).
    """
    t, s = _replay_const(torque_plant(ROBOT_D0), tau_r, tau_l)
    a = (tau_r + tau_l) / (R * MV)
    # RK4 integrates polynomials of degree <= 4 exactly: only rounding remains (~1e-15).
    assert s[:, 3] == pytest.approx(a * t, rel=1e-12, abs=1e-14)
    if tau_r == tau_l:
        assert s[:, 0] == pytest.approx(0.5 * a * t ** 2, rel=1e-12, abs=1e-14)
        assert np.all(s[:, 1] == 0.0) and np.all(s[:, 2] == 0.0) and np.all(s[:, 4] == 0.0)
    else:
        alpha = L * (tau_r - tau_l) / (R * MW_0)
        assert s[:, 4] == pytest.approx(alpha * t, rel=1e-12, abs=1e-14)
        assert s[:, 2] == pytest.approx(0.5 * alpha * t ** 2, rel=1e-12, abs=1e-14)


@pytest.mark.parametrize("d", [0.12, -0.2])
def test_equal_torques_straight_even_with_com_offset(d):
    """With d ≠ 0, ω̇ = −m_c d ω v / M_ω: ω starts at 0 and stays exactly 0."""
    robot = dataclasses.replace(RobotParams(), com_offset_m=d)
    tau = 0.15
    t, s = _replay_const(torque_plant(robot), tau, tau)
    a = 2 * tau / (R * MV)            # M_v does not depend on d
    assert np.all(s[:, 4] == 0.0) and np.all(s[:, 2] == 0.0) and np.all(s[:, 1] == 0.0)
    assert s[:, 3] == pytest.approx(a * t, rel=1e-12, abs=1e-14)
    assert s[:, 0] == pytest.approx(0.5 * a * t ** 2, rel=1e-12, abs=1e-14)


def test_opposite_torques_turn_on_the_spot_d0():
    """τ_R = −τ_L = τ, d = 0: v = 0, x = y = 0, ω̇ = 2 L τ / (R M_ω)."""
    tau = 0.02
    t, s = _replay_const(torque_plant(ROBOT_D0), tau, -tau)
    alpha = 2 * L * tau / (R * MW_0)          # = 5.9379 rad/s^2
    assert np.all(s[:, 3] == 0.0) and np.all(s[:, 0] == 0.0) and np.all(s[:, 1] == 0.0)
    assert s[:, 4] == pytest.approx(alpha * t, rel=1e-12, abs=1e-14)
    assert s[:, 2] == pytest.approx(0.5 * alpha * t ** 2, rel=1e-12, abs=1e-14)


def test_torque_limit_saturates():
    """An ideal drive commanded beyond τ_max applies τ_max: 5 N m acts as 1.9 N m."""
    t = np.linspace(0.0, 0.5, 51)
    big = ddmr.replay(torque_plant(ROBOT_D0), t, np.tile([5.0, 5.0], (51, 1)))
    lim = ddmr.replay(torque_plant(ROBOT_D0), t, np.tile([1.9, 1.9], (51, 1)))
    assert np.array_equal(big, lim)
    assert big[:, 3] == pytest.approx(2 * 1.9 / (R * MV) * t, rel=1e-12, abs=1e-14)


# ------------------------------------------------------------------ symmetry --------------

def _profile(seed, n=81, t_end=2.0, amp=10.0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, t_end, n)
    # piecewise constant, 8 levels, both channels independent
    levels = rng.uniform(-amp, amp, size=(8, 2))
    u = levels[np.minimum((t / (t_end / 8)).astype(int), 7)]
    return t, u


@pytest.mark.parametrize("plant", [Plant(), Plant(actuator=DCMotors()),
                                   torque_plant(RobotParams()),
                                   Plant(robot=RobotParams(com_offset_m=-0.1))],
                         ids=["dc", "dc-explicit", "torque", "dc-negative-d"])
def test_mirror_symmetry(plant):
    """Swapping left and right inputs mirrors the motion about the x axis:
    (x, y, θ, v, ω, i_R, i_L) -> (x, −y, −θ, v, −ω, i_L, i_R)."""
    amp = 10.0 if plant.is_dc else 0.3
    t, u = _profile(seed=1, amp=amp)
    a = ddmr.replay(plant, t, u)
    b = ddmr.replay(plant, t, u[:, ::-1])
    assert np.ptp(a[:, 1]) > 0.05 and np.ptp(a[:, 4]) > 0.5    # the motion really turns
    mirror = np.array([1, -1, -1, 1, -1])
    # Every operation the mirror touches is a sign flip (exact in IEEE arithmetic) or a
    # commutative sum, and indeed the runs agree bitwise here (measured difference 0.0).
    # 1e-10 (signals ~1-10) only allows for a compiler fusing a*b + c*d asymmetrically (FMA).
    assert b[:, :5] == pytest.approx(a[:, :5] * mirror, rel=0, abs=1e-10)
    if plant.is_dc:
        assert b[:, 5] == pytest.approx(a[:, 6], rel=0, abs=1e-10)
        assert b[:, 6] == pytest.approx(a[:, 5], rel=0, abs=1e-10)


def test_rotation_invariance_of_pose_rates():
    """The body dynamics do not depend on x, y, θ; the pose rates rotate with θ."""
    plant = Plant()
    rng = np.random.default_rng(7)
    for _ in range(20):
        s = rng.uniform(-2, 2, 7)
        u = rng.uniform(-12, 12, 2)
        th = s[2]
        ds = plant_derivative(s, u, plant)
        assert ds[0] == pytest.approx(s[3] * math.cos(th), rel=1e-14, abs=1e-15)
        assert ds[1] == pytest.approx(s[3] * math.sin(th), rel=1e-14, abs=1e-15)
        assert ds[2] == s[4]
        s2 = s.copy()
        s2[:3] = rng.uniform(-5, 5, 3)
        assert np.array_equal(plant_derivative(s2, u, plant)[3:], ds[3:])
