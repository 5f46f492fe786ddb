"""The integrator's step against the plant (``simulation.substeps = "auto"``, ddmr.scenario.checks).

Independent references: finite differences of the plant's own right-hand side for the
Jacobian, the closed-form characteristic polynomial of the motor-body pairs for its
eigenvalues, RK4's stability polynomial written out by hand, and open-loop replays at the
chosen step against a 10x finer one (and at a step past RK4's stability limit, which must
blow up)."""

import dataclasses
import math

import numpy as np
import pytest

from ddmr.model.params import MotorParams, Payload, RobotParams
from ddmr.model.plant import DCMotors, IdealTorque, Plant, plant_derivative
from ddmr.scenario import ScenarioError, build, validate_data
from ddmr.scenario.checks import (STEP_TOLERANCE, Mode, largest_step_s, plant_jacobian, plant_modes,
                                  plant_phases,
                                  stability_function, step_error, substeps_needed)
from ddmr.scenario.checks.step import _blocks
from ddmr.sim.engine import replay

USER_ROBOT = RobotParams(chassis_mass_kg=3.0, wheel_radius_m=0.05, half_track_m=0.15)
USER_MOTOR = MotorParams(armature_resistance_ohm=4.0, armature_inductance_h=1.5e-3, torque_constant_nm_a=0.035,
                         back_emf_constant_v_s_rad=0.035, gear_ratio=19.0, gear_efficiency=0.85,
                         supply_voltage_v=24.0)
USER = Plant(robot=USER_ROBOT, actuator=DCMotors(motor=USER_MOTOR))
USER_DOC = {"robot": {"chassis_mass_kg": 3.0, "wheel_radius_m": 0.05, "half_track_m": 0.15},
            "motors": {"armature_resistance_ohm": 4.0, "armature_inductance_h": 1.5e-3,
                       "torque_constant_nm_a": 0.035, "back_emf_constant_v_s_rad": 0.035, "gear_ratio": 19.0,
                       "gear_efficiency": 0.85, "supply_voltage_v": 24.0}}
FRICTION = Plant(robot=RobotParams(com_offset_m=0.3),
                 actuator=DCMotors(motor=MotorParams(viscous_friction_nm_s_rad=0.02, rotor_inertia_kgm2=1e-6,
                                                     gear_efficiency=0.8)))


@pytest.mark.parametrize("plant", [Plant(), USER, FRICTION, Plant(actuator=IdealTorque())],
                         ids=["paper", "user", "friction", "torque"])
@pytest.mark.parametrize("state", [(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), (0.3, -0.2, 0.7, 0.8, -1.5, 2.0, -1.0),
                                   (1.0, 2.0, -2.5, -0.4, 3.0, -4.0, 0.5)])
def test_jacobian_is_that_of_the_plant_rhs(plant, state):
    """Central differences of plant_derivative (the compiled right-hand side) against the
    hand-derived Jacobian, away from the input's saturation."""
    x = np.array(state[: plant.n_state])
    u = np.array([3.0, -2.0]) if plant.is_dc else np.array([0.3, -0.2])
    J = plant_jacobian(plant, theta=x[2], v=x[3], omega=x[4], currents=tuple(x[5:7]) if plant.is_dc else (0.0, 0.0))
    fd = np.empty_like(J)
    for j in range(plant.n_state):
        step = 1e-6 * max(1.0, abs(x[j]))
        dx = np.zeros(plant.n_state)
        dx[j] = step
        fd[:, j] = (plant_derivative(x + dx, u, plant) - plant_derivative(x - dx, u, plant)) / (2 * step)
    scale = np.maximum(1.0, np.abs(J))
    assert np.max(np.abs(fd - J) / scale) < 1e-6
    # the vectorised block the modes are computed from is the same matrix (the motors driving
    # the wheels; with η < 1 a second one with the wheels driving the motors)
    driving = plant_jacobian(plant, theta=x[2], v=x[3], omega=x[4])
    assert np.array_equal(_blocks(plant, [(x[3], x[4])])[0], driving[3:, 3:])


@pytest.mark.parametrize("plant", [Plant(), USER, FRICTION], ids=["paper", "user", "friction"])
def test_eigenvalues_at_rest_are_those_of_the_closed_form_pairs(plant):
    """At rest the motor-body block splits into the common-mode pair (v, i_R + i_L) and the
    differential pair (ω, i_R − i_L): λ² + (R_a/L_a + 2b/(R² M)) λ + 2 (k_τ k_e + b R_a) g/(R² M L_a) = 0,
    g = 1, M = M_v and g = L², M = M_ω."""
    c = plant.consts()
    want = []
    for g, M in ((1.0, c.M_v), (c.L ** 2, c.M_w)):
        want += list(np.roots([1.0, c.R_a / c.L_a + 2 * c.b * g / (c.R ** 2 * M),
                               2 * (c.k_tau * c.k_emf + c.b * c.R_a) * g / (c.R ** 2 * M * c.L_a)]))
    got = np.linalg.eigvals(plant_jacobian(plant)[3:, 3:])
    assert np.allclose(np.sort_complex(got), np.sort_complex(np.array(want, complex)), rtol=1e-9)


def test_rk4_stability_polynomial():
    z = np.array([-0.3, -2.785, -1.0 + 2.0j, 0.5j])
    assert np.allclose(stability_function("rk4", z), 1 + z + z ** 2 / 2 + z ** 3 / 6 + z ** 4 / 24)
    assert abs(stability_function("rk4", -2.78)) < 1 < abs(stability_function("rk4", -2.79))
    assert np.allclose(stability_function("euler", z), 1 + z)
    # E(z) ≈ |z|⁴/120 · e^{|z|} for small real z (the leading term of e^z − R(z) is z⁵/120)
    assert step_error("rk4", -0.01) == pytest.approx(1e-8 / 120 * math.exp(0.01), rel=1e-2)


def test_paper_robot_keeps_four_substeps_at_1khz():
    """The criterion's numbers for the paper's robot and assumed motor: E = 5.7e-5 per time
    constant with 4 substeps at 1 kHz, 1.9e-4 with 3 (so the reproduction's numbers stay)."""
    modes = plant_modes(plant_phases(Plant(), [Payload(mass_kg=1.0, time_s=5.0)]))
    fastest = max(modes, key=lambda m: abs(m.rate))
    assert abs(fastest.rate) == pytest.approx(1094.0, rel=1e-3)         # with the payload: ~R_a/L_a
    assert substeps_needed(modes, 1e-3) == 4
    assert step_error("rk4", 1e-3 / 4 * fastest.rate) < STEP_TOLERANCE < step_error("rk4", 1e-3 / 3 * fastest.rate)
    for mode in ("sampled", "continuous"):
        for loop in ("pid", "smc"):
            spec = build(validate_data({"simulation": {"mode": mode}, "controller": {"velocity_loop": loop},
                                        "disturbances": {"payload": [{"mass_kg": 1.0, "time_s": 5.0}]}}))
            assert spec.sim_kwargs["substeps"] == 4, (mode, loop)


def test_user_robot_substeps():
    """The 3 kg / 24 V robot (L_a/R_a = 0.375 ms, fastest mode 1/2645 s): 9 at 1 kHz, 86 at 100 Hz."""
    assert substeps_needed(plant_modes([USER]), 1e-3) == 9
    assert substeps_needed(plant_modes([USER]), 1e-2) == 86
    for period, n in ((1e-3, 9), (1e-2, 86)):
        doc = {**USER_DOC, "controller": {"pid": {"kd": 0.0}}, "simulation": {"control_period_s": period}}
        assert build(validate_data(doc)).sim_kwargs["substeps"] == n


def _random_inputs(plant, period, duration, seed=1):
    t = np.arange(0.0, duration + period / 2, period)
    u = np.random.default_rng(seed).uniform(-1.0, 1.0, (t.size, 2)) * plant.input_limit
    return t, u


# the user's robot with a lossless gearbox: random full-range inputs make a lossy one switch between
# driving and driven at every other sample, a kink of the right-hand side where RK4 loses its order
# (2.6e-4 at 9 steps with eta = 0.85); the step rule is about the smooth electrical mode
USER_SMOOTH = Plant(robot=USER.robot, actuator=DCMotors(motor=dataclasses.replace(USER.actuator.motor,
                                                                                  gear_efficiency=1.0)))


@pytest.mark.parametrize("plant, n", [(Plant(), 4), (USER_SMOOTH, 9)], ids=["paper", "user"])
def test_chosen_step_against_a_ten_times_finer_replay(plant, n):
    """Random inputs, held for 1 ms each, replayed open loop: at the chosen step the currents
    at the sample instants are within the 1e-4 target of a 10x finer replay (relative to the
    largest current); with half the substeps they are not."""
    assert substeps_needed(plant_modes([plant]), 1e-3) == n
    t, u = _random_inputs(plant, 1e-3, 0.5)
    fine = replay(plant, t, u, max_step_s=1e-3 / n / 10)

    def error(m):
        x = replay(plant, t, u, max_step_s=1e-3 / m)
        return np.max(np.abs(x[:, 5:7] - fine[:, 5:7])) / np.max(np.abs(fine[:, 5:7]))
    assert error(n) <= STEP_TOLERANCE < error(n // 2)


def test_a_step_past_rk4s_stability_limit_blows_up():
    """The user's motor at 100 Hz: 10 steps per period (h|λ| = 2.65 < 2.785) stay bounded, 9
    (h|λ| = 2.94) blow up — the issue's "diverged at t = 0.03 s" with 4 steps, for any input."""
    h_limit = 2.785 / max(abs(m.rate) for m in plant_modes([USER]))
    assert 1e-2 / 10 < h_limit < 1e-2 / 9
    t, u = _random_inputs(USER, 1e-2, 2.0)
    replay(USER, t, u, max_step_s=1e-2 / 10)
    with pytest.raises(FloatingPointError):
        replay(USER, t, u, max_step_s=1e-2 / 9)


def _user_100hz(**sim):
    doc = {**USER_DOC, "trajectory": {"kind": "line", "speed_m_s": 0.5},
           "controller": {"pid": {"kp": 20.0, "ki": 65.0, "kd": 0.0}},
           "simulation": {"duration_s": 10.0, "control_period_s": 0.01, **sim}}
    return validate_data(doc)


def test_100hz_run_on_the_user_motor_tracks_with_auto():
    spec = build(_user_100hz())
    assert spec.sim_kwargs["substeps"] == 86
    result = spec.simulate()
    assert result.ok and float(np.max(result["position_error"][result.t_s >= 9.0])) < 1e-3
    # the library still runs what it is given: 4 steps per period diverge at once
    four = dataclasses.replace(spec, sim_kwargs={**spec.sim_kwargs, "substeps": 4}).simulate()
    assert not four.ok and four.diverged_at_s < 0.1


def test_explicit_substeps_too_small_is_refused_with_the_count_that_works():
    """Unstable (h|λ| = 6.6 > 2.785) or inaccurate past REFUSE_TOLERANCE = 1e-3: refused,
    naming the smallest count accepted and the one "auto" takes."""
    with pytest.raises(ScenarioError) as info:
        _user_100hz(substeps=4)
    assert info.value.problems == [
        '<scenario>: simulation.substeps: 4 gives a 2.5 ms RK4 step, unstable on the motors\' electrical mode '
        '(time constant 0.378 ms); use at least 51, or "auto" (86)']
    with pytest.raises(ScenarioError, match=r"40 gives a 0.25 ms RK4 step, inaccurate on the motors' electrical "
                                            r"mode \(time constant 0.378 ms: RK4's error 0.0028 per time constant"):
        _user_100hz(substeps=40)
    # a count chosen by hand is refused past 1e-3 per time constant ("auto" keeps to 1e-4)
    assert build(_user_100hz(substeps=51)).sim_kwargs["substeps"] == 51
    with pytest.raises(ScenarioError, match=r"50 gives a 0.2 ms RK4 step, inaccurate .* more than 0.001\); "
                                            r'use at least 51, or "auto" \(86\)'):
        _user_100hz(substeps=50)
    # the paper's robot at 1 kHz: 3 is accepted (1.9e-4), 2 is not (1.15e-3)
    assert build(validate_data({"simulation": {"substeps": 3}})).sim_kwargs["substeps"] == 3
    with pytest.raises(ScenarioError, match=r'use at least 3, or "auto" \(4\)'):
        validate_data({"simulation": {"substeps": 2}})


def test_substeps_auto_follows_the_mismatch_and_the_integrator():
    """The real plant is what is integrated: a real inductance 4x smaller needs ~4x the steps."""
    base = {"simulation": {"control_period_s": 1e-3}}
    assert build(validate_data(base)).sim_kwargs["substeps"] == 4
    fast = {**base, "disturbances": {"mismatch": {"armature_inductance_h": 0.25}}}
    assert build(validate_data(fast)).sim_kwargs["substeps"] == 15
    assert build(validate_data({"simulation": {"integrator": "heun"}})).sim_kwargs["substeps"] == 45


def test_ideal_torque_drives_need_one_step():
    for mode in ("sampled", "continuous"):
        s = validate_data({"actuator": {"kind": "torque"}, "simulation": {"mode": mode}})
        assert build(s).sim_kwargs["substeps"] == 1


def test_continuous_mode_counts_the_controllers_filters():
    """A 20 µs derivative filter integrated by RK4 needs h <= 0.31 · 20 µs (the motors alone: 4)."""
    s = validate_data({"simulation": {"mode": "continuous"}, "controller": {"pid": {"derivative_filter_s": 2e-5}}})
    n = build(s).sim_kwargs["substeps"]
    assert n == math.ceil(1e-3 / largest_step_s([Mode(complex(-5e4, 0.0), "filter")])) > 150
    # sampled, the same filter is refused by the Euler rule instead, naming the key to change
    with pytest.raises(ScenarioError, match=r"controller.pid.derivative_filter_s\); a sampled filter is then "
                                            r"unstable: lower simulation.control_period_s or raise "
                                            r"controller.pid.derivative_filter_s"):
        validate_data({"controller": {"pid": {"derivative_filter_s": 2e-5}}})


def test_a_switched_off_derivative_filter_does_not_limit_the_sample_period():
    """kd = 0: the 5 ms filter is unused, so 20 ms sampling is allowed (the filter state
    stands still instead of overflowing) and the run tracks."""
    doc = {"controller": {"pid": {"kp": 20.0, "ki": 10.0, "kd": 0.0}}, "trajectory": {"kind": "line", "speed_m_s": 0.5},
           "simulation": {"duration_s": 20.0, "control_period_s": 0.02}}
    result = build(validate_data(doc)).simulate()
    assert result.ok and float(np.max(result["position_error"][-100:])) < 0.01
    with pytest.raises(ScenarioError, match=r"0.02 s exceeds the controller's smallest filter time constant "
                                            r"0.005 s \(controller.pid.derivative_filter_s\)"):
        validate_data({**doc, "controller": {"pid": {"kd": 0.1}}})
    # the anti-windup tracking time still counts (kd = 0: T_t = T_i = kp/ki)
    with pytest.raises(ScenarioError, match=r"constant 0.01 s \(controller.pid.tracking_time_s\)"):
        validate_data({**doc, "controller": {"pid": {"kd": 0.0, "tracking_time_s": 0.01}}})


def test_sweep_batches_group_by_the_resolved_substeps():
    """Runs of one sweep chunk whose "auto" resolves differently (a drawn motor) go to
    separate batches, each equal to the run simulated alone."""
    from ddmr.sim.batch import simulate_batch
    from ddmr.sweep.run import simulate_runs
    runs = []
    for factor in (1.0, 0.25, 1.0):
        doc = {"simulation": {"duration_s": 0.5}, "disturbances": {"mismatch": {"armature_inductance_h": factor}}}
        s = validate_data(doc)
        runs.append((s, build(s)))
    assert [spec.sim_kwargs["substeps"] for _, spec in runs] == [4, 15, 4]
    out = simulate_runs(runs)
    for j, (_, spec) in enumerate(runs):
        assert out["e_y_rms"][j] == simulate_batch([spec])["e_y_rms"][0]
