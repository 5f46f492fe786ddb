"""Super-twisting velocity loop (``velocity_loop = "sta"``).

Three layers, each against something ddmr's code does not compute itself:

* the error dynamics Levant's algorithm is (integrated here, by our own Euler loop): finite
  time convergence under a perturbation with ``|ρ̇| <= L`` and Levant's gains (the residual
  is the discretisation's, O(h²) in σ and O(h) in x₂, so it vanishes as h → 0), and the
  homogeneity signature of finite-time stability (initial condition (λ² σ₀, λ x₂₀) →
  convergence time λ T), with a linear loop as the control that fails both;
* the compiled law against the formula written out by hand, and against the plant: on the
  nominal ideal-torque plant it produces σ̇ = −k₁ |σ|^½ sgn σ − z; with DC motors its
  voltages hold the commanded torque's current at equilibrium;
* the issue's acceptance on the paper's experiment at 1 kHz sampled.
"""

import dataclasses
import math

import numba
import numpy as np
import pytest

import ddmr
from ddmr import DCMotors, IdealTorque, MotorParams, Plant, RobotParams
from ddmr.analysis.metrics import run_metrics
from ddmr.control.dispatch import loop_law
from ddmr.control.protocol import kernel_loop_consts
from ddmr.control.super_twisting import SuperTwistingVelocity, levant_gains
from ddmr.model import plant_derivative
from ddmr.model.plant import ACTUATOR_TORQUE

# ------------------------------------------------------------ the error dynamics ---------

NO_PERTURBATION, WORST_CASE, SMOOTH = 0, 1, 2


@numba.njit(cache=False)
def _sta_euler(sigma0, x0, k1, k2, lip, perturbation, linear, h, t_end, box_sigma, box_x):
    """Explicit Euler on σ̇ = −k₁ |σ|^½ sgn σ + x₂, ẋ₂ = −k₂ sgn σ + ρ̇(t) (or, with
    ``linear``, on the linear loop σ̇ = −k₁ σ + x₂, ẋ₂ = −k₂ σ + ρ̇).

    ``ρ̇``: 0; ``WORST_CASE`` L sgn σ̇ (the perturbation that most slows the twisting: it
    opposes the deceleration of σ while σ moves away from 0 and adds to its acceleration on
    the way back, Levant's majorant); ``SMOOTH`` L cos 7t. Returns ``(T, max |σ|, max |x₂|)``:
    T the time after which (σ, x₂) stays in the box ``|σ| <= box_sigma, |x₂| <= box_x``
    (``t_end`` if it is outside at the end), the maxima over the second half of the run."""
    s, x = sigma0, x0
    n = int(round(t_end / h))
    t_in = 0.0
    s_max = 0.0
    x_max = 0.0
    for i in range(n):
        sg = 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)
        if linear:
            sd = -k1 * s + x
            xd = -k2 * s
        else:
            sd = -k1 * math.sqrt(abs(s)) * sg + x
            xd = -k2 * sg
        if perturbation == WORST_CASE:
            xd += lip * (1.0 if sd > 0.0 else -1.0)
        elif perturbation == SMOOTH:
            xd += lip * math.cos(7.0 * i * h)
        s += h * sd
        x += h * xd
        if abs(s) > box_sigma or abs(x) > box_x:
            t_in = (i + 1) * h
        if i >= n // 2:
            s_max = max(s_max, abs(s))
            x_max = max(x_max, abs(x))
    return t_in, s_max, x_max


# the two channels of the default loop: L = 400 m/s³ (v), 4000 rad/s³ (ω)
CHANNELS = {"v": 400.0, "omega": 4000.0}
H = 1e-6          # Euler step [s]; the finer run uses H/4
T_END = 1.0       # [s]: more than 6 times the slowest convergence time measured (0.15 s)


def _boxes(k1, k2, h):
    """The box that counts as "at 0" for step ``h``: the discrete super-twisting loop chatters
    at |σ| ~ (k₂ h/k₁)², |x₂| ~ k₂ h (one step of the integral's slope k₂, and the σ at which
    k₁ |σ|^½ matches it). Measured residuals, in those units: 1.05 and 1.0 unperturbed, up to
    13 and 4.1 perturbed; the box is 200 and 20 of them, so entering it means convergence,
    not chattering at its edge."""
    return 200.0 * (k2 * h / k1) ** 2, 20.0 * k2 * h


@pytest.mark.parametrize("perturbation", [WORST_CASE, SMOOTH], ids=["worst-case", "smooth"])
@pytest.mark.parametrize("channel", list(CHANNELS))
def test_error_dynamics_converge_in_finite_time(channel, perturbation):
    """With |ρ̇| <= L and Levant's gains, (σ, x₂) reaches 0 by a time T that does not depend on
    the step (so it is a property of the ODE, not of the discretisation) and stays there: what
    is left is the discretisation's O(h²) and O(h) chattering, which a 4 times finer step
    shrinks 16 and 4 times. The initial condition x₂₀ = ρ(0) − z(0) = 2 (z starts at 0)."""
    lip = CHANNELS[channel]
    k1, k2 = levant_gains(lip)
    box_s, box_x = _boxes(k1, k2, H)
    coarse = _sta_euler(0.2, 2.0, k1, k2, lip, perturbation, False, H, T_END, box_s, box_x)
    fine = _sta_euler(0.2, 2.0, k1, k2, lip, perturbation, False, H / 4, T_END, box_s, box_x)
    t_c, t_f = coarse[0], fine[0]
    # reached, well within the run, and at the same time with either step. The entry time
    # moves by O(h) steps and by the time the finer run takes to cross the box: measured
    # relative differences 1e-3 to 2e-3; 1 % asserted
    assert 0.0 < t_c < T_END / 4 and 0.0 < t_f < T_END / 4, (t_c, t_f)
    assert t_f == pytest.approx(t_c, rel=0.01)
    # it stays: over the second half, both well inside the box (the maxima are over
    # t >= T_END/2 > 2 T), and the residual is the discretisation's: ratios 16 (σ) and 4 (x₂)
    # for h/4, measured 9..16 and 3.3..4.1 (the worst-case perturbation switches with the
    # samples, which blurs the ratio); asserted within a factor 2 of the exponents' 16 and 4
    assert coarse[1] < box_s / 10 and coarse[2] < box_x / 4
    assert 8.0 <= coarse[1] / fine[1] <= 32.0, coarse[1] / fine[1]
    assert 2.0 <= coarse[2] / fine[2] <= 8.0, coarse[2] / fine[2]


@pytest.mark.parametrize("perturbation", [WORST_CASE, SMOOTH], ids=["worst-case", "smooth"])
def test_a_linear_loop_fails_the_same_check(perturbation):
    """The control: a critically damped linear loop of the same bandwidth (k₁ = 2√k₂, k₂ =
    Levant's) under the same perturbation keeps an error of order L/k₂ = 0.9, whatever the
    step: the check above can tell an exact (finite-time, perturbation-rejecting) loop from an
    asymptotic one."""
    lip = CHANNELS["v"]
    _, k2 = levant_gains(lip)
    k1 = 2.0 * math.sqrt(k2)
    coarse = _sta_euler(0.2, 2.0, k1, k2, lip, perturbation, True, H, T_END, 1e9, 1e9)
    fine = _sta_euler(0.2, 2.0, k1, k2, lip, perturbation, True, H / 4, T_END, 1e9, 1e9)
    assert coarse[1] > 0.5 * lip / k2            # measured 0.82 and 0.91 (L/k₂ = 0.909)
    assert coarse[1] / fine[1] == pytest.approx(1.0, abs=1e-3)


def _convergence_time(sigma0, x0, k1, k2, linear):
    # a fixed absolute box, far below the smallest initial condition (homogeneous norm
    # |σ|^½ + |x₂|/√k₂: box 4.6e-4 against 0.3 for λ = 1/2) and far above the h = 2.5e-7
    # residual (1.4e-11, 1.1e-4)
    return _sta_euler(sigma0, x0, k1, k2, 0.0, NO_PERTURBATION, linear, 2.5e-7, 4.0, 1e-7, 3e-3)[0]


def test_convergence_time_scales_with_the_initial_condition():
    """Unperturbed, the super-twisting loop is homogeneous of degree −1 with weights (2, 1):
    (σ, x₂, t) → (λ² σ, λ x₂, λ t) maps solutions to solutions, so the time to reach 0 from
    (λ² σ₀, λ x₂₀) is λ T. Measured with a fixed box, the box's own crossing time (a fraction
    ~ box norm / initial norm <= 1.5e-3 of T) and the step (1e-5 T) are the errors: measured
    ratios 0.4996, 2.0001, 4.0007 for λ = 1/2, 2, 4; asserted to 1 %. A linear loop's time
    grows only by log λ over its decay rate: it does not scale."""
    k1, k2 = levant_gains(CHANNELS["v"])
    t1 = _convergence_time(0.2, -3.0, k1, k2, False)
    assert 0.01 < t1 < 1.0                            # measured 0.0419 s
    for lam in (0.5, 2.0, 4.0):
        t = _convergence_time(lam ** 2 * 0.2, lam * -3.0, k1, k2, False)
        assert t / t1 == pytest.approx(lam, rel=0.01), (lam, t / t1)
    # the same measurement on a linear loop (critically damped at 20 1/s): T(4)/T(1) = 1.14
    lin1 = _convergence_time(0.2, -3.0, 40.0, 400.0, True)
    lin4 = _convergence_time(16 * 0.2, 4 * -3.0, 40.0, 400.0, True)
    assert 1.0 < lin4 / lin1 < 1.5, lin4 / lin1


def test_levant_gains():
    k1, k2 = levant_gains(400.0)
    assert (k1, k2) == pytest.approx((30.0, 440.0), rel=1e-15)
    # the defaults are Levant's gains for the L of their docstring
    loop = SuperTwistingVelocity()
    assert (loop.k1_v, loop.k2_v) == pytest.approx(levant_gains(400.0), rel=1e-3)
    assert (loop.k1_w, loop.k2_w) == pytest.approx(levant_gains(4000.0), rel=1e-3)


# ------------------------------------------------------------ the compiled law -----------

FRICTION = MotorParams(viscous_friction_nm_s_rad=0.01, gear_efficiency=0.8, rotor_inertia_kgm2=2e-6)
LAW_PLANTS = {
    "torque": Plant(actuator=IdealTorque(torque_limit_nm=100.0)),
    "dc": Plant(),
    "dc-friction-eta-rotor": Plant(actuator=DCMotors(motor=FRICTION)),
    "dc-negative-d": Plant(robot=RobotParams(com_offset_m=-0.07)),
}
LOOP = SuperTwistingVelocity(k1_v=12.0, k2_v=150.0, k1_w=40.0, k2_w=900.0)   # four distinct gains


def _by_hand(name, s, e_v, e_w, vc_dot, wc_dot, z, loop):
    """The law written out from the SPEC model and Table A1 (no ddmr constants)."""
    robot = LAW_PLANTS[name].robot
    motor = LAW_PLANTS[name].actuator.motor if name != "torque" else MotorParams()
    m_c, m_w, d = robot.chassis_mass_kg, robot.wheel_mass_kg, robot.com_offset_m
    R, L = robot.wheel_radius_m, robot.half_track_m
    b = motor.viscous_friction_nm_s_rad if name != "torque" else 0.0
    N = motor.gear_ratio
    i_w = robot.wheel_inertia_axle_kgm2 + (N * N * motor.rotor_inertia_kgm2 if name != "torque" else 0.0)
    m = m_c + 2 * m_w
    inertia = robot.chassis_inertia_kgm2 + m_c * d * d + 2 * m_w * L * L + 2 * robot.wheel_inertia_diameter_kgm2
    M_v, M_w = m + 2 * i_w / R ** 2, inertia + 2 * L * L * i_w / R ** 2
    v, w = s[3], s[4]
    w_r, w_l = (v + L * w) / R, (v - L * w) / R
    # the drift with zero drive torque: friction −b ω_j at each wheel
    f_v = (m_c * d * w * w - b * (w_r + w_l) / R) / M_v
    f_w = (-m_c * d * w * v - L * b * (w_r - w_l) / R) / M_w
    b_v, b_w = 1 / (R * M_v), L / (R * M_w)
    sgn = np.sign
    u1 = (vc_dot - f_v + loop.k1_v * math.sqrt(abs(e_v)) * sgn(e_v) + z[0]) / b_v
    u2 = (wc_dot - f_w + loop.k1_w * math.sqrt(abs(e_w)) * sgn(e_w) + z[1]) / b_w
    tau_r, tau_l = (u1 + u2) / 2, (u1 - u2) / 2
    rates = (loop.k2_v * sgn(e_v), loop.k2_w * sgn(e_w))
    if name == "torque":
        return tau_r, tau_l, rates
    k_tau = motor.gear_efficiency * N * motor.torque_constant_nm_a
    k_emf = N * motor.back_emf_constant_v_s_rad
    R_a = motor.armature_resistance_ohm
    return R_a * tau_r / k_tau + k_emf * w_r, R_a * tau_l / k_tau + k_emf * w_l, rates


def _random_inputs(rng, zero_error=False):
    s = np.r_[rng.uniform(-2, 2, 2), rng.uniform(-math.pi, math.pi), rng.uniform(-1.5, 1.5),
              rng.uniform(-4, 4), rng.uniform(-3, 3, 2), rng.uniform(0, 5)]
    e = np.zeros(2) if zero_error else rng.uniform(-0.3, 0.3, 2) * 10.0 ** rng.uniform(-4, 0, 2)
    return s, e[0], e[1], rng.uniform(-2, 2), rng.uniform(-5, 5), rng.uniform(-50, 50, 2)


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("name", list(LAW_PLANTS))
def test_law_matches_formula_by_hand(name, seed):
    rng = np.random.default_rng(seed)
    plant = LAW_PLANTS[name]
    s, e_v, e_w, vc_dot, wc_dot, z = _random_inputs(rng, zero_error=seed == 0)
    pn = plant.consts()
    u_r, u_l, rates, s1, s2 = SuperTwistingVelocity.law(LOOP.kernel_consts(plant), s, e_v, e_w, vc_dot, wc_dot,
                                                        z, pn, plant.input_limit)
    want_r, want_l, want_rates = _by_hand(name, s, e_v, e_w, vc_dot, wc_dot, z, LOOP)
    # rounding of terms up to ~1e2 (torques ~ z/b ~ 5 N m; voltages ~ R_a τ/k_tau ~ 30 V)
    assert (u_r, u_l) == pytest.approx((want_r, want_l), rel=1e-12, abs=1e-11)
    assert tuple(rates) == pytest.approx(want_rates, abs=0)
    assert (s1, s2) == (e_v, e_w)                      # the sliding variables are the errors
    # and the generated dispatch of the kernels gives the same numbers
    via = loop_law(kernel_loop_consts(LOOP, plant), s, e_v, e_w, vc_dot, wc_dot,
                   np.r_[z, np.zeros(4)], pn, plant.input_limit)
    assert via[:2] == (u_r, u_l) and via[2][:2] == tuple(rates) and via[2][2:] == (0.0,) * 4


@pytest.mark.parametrize("seed", range(6))
def test_law_gives_the_super_twisting_error_dynamics(seed):
    """On the nominal ideal-torque plant (ρ = 0) the law makes σ̇ = v̇_c − v̇ = −k₁ |σ|^½ sgn σ − z
    per channel, v̇ and ω̇ from the plant's own right-hand side."""
    rng = np.random.default_rng(seed)
    plant = LAW_PLANTS["torque"]
    s, e_v, e_w, vc_dot, wc_dot, z = _random_inputs(rng)
    u_r, u_l, rates, _, _ = SuperTwistingVelocity.law(LOOP.kernel_consts(plant), s, e_v, e_w, vc_dot, wc_dot,
                                                      z, plant.consts(), plant.input_limit)
    sd = plant_derivative(s[:5], [u_r, u_l], plant)
    want_v = -LOOP.k1_v * math.sqrt(abs(e_v)) * np.sign(e_v) - z[0]
    want_w = -LOOP.k1_w * math.sqrt(abs(e_w)) * np.sign(e_w) - z[1]
    # terms of up to |z| = 50 and |ω̇_c| = 5 cancel: 1e-12 absolute
    assert vc_dot - sd[3] == pytest.approx(want_v, abs=1e-12)
    assert wc_dot - sd[4] == pytest.approx(want_w, abs=1e-12)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("name", ["dc", "dc-friction-eta-rotor", "dc-negative-d"])
def test_dc_voltages_hold_the_commanded_torque(name, seed):
    """With DC motors the law's voltages are those at which the current giving its torques is
    in equilibrium, L_a di/dt = u − R_a i − K_b N ω_j = 0 at i = τ/(η N K_t) (the inductance
    neglected): checked on the DC plant's own current equation, and at that current the DC
    plant (its own model, rotor inertia and friction included) has σ̇ = −k₁ |σ|^½ sgn σ − z.
    The torques are the law's on the same constants with the actuator set to ideal torque."""
    rng = np.random.default_rng(seed)
    # a supply high enough that the plant does not clip the random commands (the law does not
    # read it)
    base = LAW_PLANTS[name]
    dc = Plant(robot=base.robot, actuator=DCMotors(motor=dataclasses.replace(base.actuator.motor,
                                                                             supply_voltage_v=1e4)))
    pn = dc.consts()
    k = LOOP.kernel_consts(dc)
    while True:     # (η < 1: where the motors drive the wheels, the law's motoring model is the plant)
        s, e_v, e_w, vc_dot, wc_dot, z = _random_inputs(rng)
        tau = SuperTwistingVelocity.law(k, s, e_v, e_w, vc_dot, wc_dot, z, pn._replace(actuator=ACTUATOR_TORQUE),
                                        100.0)[:2]
        w = (s[3] + base.robot.half_track_m * s[4], s[3] - base.robot.half_track_m * s[4])
        if base.actuator.motor.gear_efficiency == 1.0 or all(t * wj >= 0 for t, wj in zip(tau, w)):
            break
    u = SuperTwistingVelocity.law(k, s, e_v, e_w, vc_dot, wc_dot, z, pn, dc.input_limit)[:2]
    motor = dc.actuator.motor
    k_tau = motor.gear_efficiency * motor.gear_ratio * motor.torque_constant_nm_a
    s_eq = s[:7].copy()
    s_eq[5:7] = np.array(tau) / k_tau
    sd = plant_derivative(s_eq, u, dc)
    # di/dt ~ |u|/L_a ~ 1e4 A/s per term: rounding of 1e-9 A/s
    assert sd[5:7] == pytest.approx([0.0, 0.0], abs=1e-9)
    assert vc_dot - sd[3] == pytest.approx(-LOOP.k1_v * math.sqrt(abs(e_v)) * np.sign(e_v) - z[0], abs=1e-11)
    assert wc_dot - sd[4] == pytest.approx(-LOOP.k1_w * math.sqrt(abs(e_w)) * np.sign(e_w) - z[1], abs=1e-11)


def test_init_starts_the_integrals_at_zero():
    k = LOOP.kernel_consts(Plant())
    assert tuple(SuperTwistingVelocity.init(k, 0.3, -0.2)) == (0.0, 0.0)


# ------------------------------------------------------------ the acceptance -----

PAYLOAD = {"payload": [{"mass_kg": 1.0, "time_s": 5.0}]}


def _paper_run(loop, disturbances=None):
    data = {"controller": {"velocity_loop": loop}, "simulation": {"mode": "sampled", "control_period_s": 1e-3}}
    if disturbances:
        data["disturbances"] = disturbances
    result = ddmr.scenario.build(ddmr.scenario.validate_data(data)).simulate()
    return result, run_metrics(result)


@pytest.fixture(scope="module")
def paper_runs():
    return {"sta": _paper_run("sta"), "smc": _paper_run("smc"), "sta-payload": _paper_run("sta", PAYLOAD)}


def test_sta_tracks_the_paper_path_at_1khz(paper_runs):
    """The paper's robot and path (sine then line, 20 s, DC motors), 1 kHz sampled: after
    10 s the position error stays below 5 mm (measured 0.097 mm with the defaults)."""
    r, m = paper_runs["sta"]
    assert r.ok
    assert m["max_position_error_late_m"] < 5e-3, m["max_position_error_late_m"]
    assert r["x"][-1] == pytest.approx(20.0, abs=0.01)          # it ran the course
    assert r.meta["mode"] == "sampled" and r.meta["control_period_s"] == 1e-3


def test_sta_input_is_ten_times_calmer_than_sgn_smc(paper_runs):
    """Total variation of the wheel voltages at most a tenth of the paper's sgn SMC in the
    same setting (measured 242 V/s against 6205 V/s: 0.039). The SMC's first-order sgn
    switches at the sample rate; the super-twisting command is continuous."""
    _, sta = paper_runs["sta"]
    smc_result, smc = paper_runs["smc"]
    assert smc_result.ok
    ratio = sta["control_total_variation_v_per_s"] / smc["control_total_variation_v_per_s"]
    assert ratio <= 0.1, ratio


def test_sta_keeps_tracking_with_the_payload(paper_runs):
    """The paper's 1 kg payload on the chassis at 5 s (the controller is not told; +118 % of
    the chassis, M_v 0.85 → 1.85 kg). Measured: 0.030 mm at most between the landing and the
    transition at 2π (0.015 mm without the payload), 0.33 mm after 10 s (0.097 mm without).
    Asserted: below 1 mm (one count of a 600-count wheel encoder) from the landing to the
    transition, the acceptance's 5 mm after 10 s, and the path recaptured (5 cm) after the
    transition, which the heavier robot takes with 70 mm at most (a recovery 1.7 s after the
    landing, 0.4 s after the transition)."""
    r, m = paper_runs["sta-payload"]
    assert r.ok and r.meta["landing_steps"] == (5000,)
    t, err = r.t_s, r["position_error"]
    between = (t >= 5.0) & (t < 2 * math.pi)
    assert np.max(err[between]) < 2 * math.pi * 0.10 / 600, np.max(err[between])
    assert m["max_position_error_late_m"] < 5e-3, m["max_position_error_late_m"]
    assert m["payload1_recovery_time_s"] is not None and m["payload1_recovery_time_s"] < 10.0 - 5.0
    assert r["x"][-1] == pytest.approx(20.0, abs=0.01)
