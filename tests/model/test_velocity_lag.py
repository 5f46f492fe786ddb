"""``actuator.kind = "velocity_lag"`` (issue 23): wheels that follow their commanded speeds
with a first-order lag, an acceleration limit and a transport delay. Checked against the
closed forms of a step (exponential; ramp then exponential), of a turn on the spot, against
an open-loop fine-step replay of the closed loop's own commands shifted by the delay, and
the batch engine against the single-run one, bit for bit."""

import math

import numpy as np
import pytest

from ddmr.analysis.metrics import run_metrics
from ddmr.control import Backstepping, IdealVelocityLoop, PIDVelocity, TrackingController
from ddmr.model.params import Payload, RobotParams
from ddmr.model.plant import Plant
from ddmr.model.velocity_lag import VelocityLag
from ddmr.scenario.build import RunSpec
from ddmr.sim.batch import simulate_batch
from ddmr.sim.disturbances import Disturbances
from ddmr.sim.engine import replay, simulate
from ddmr.trajectory import Circle

R, L = 0.033, 0.08                   # a small robot (TurtleBot3-like wheels and track)
ROBOT = RobotParams(wheel_radius_m=R, half_track_m=L, chassis_mass_kg=1.0)


def _plant(**kw):
    return Plant(robot=ROBOT, actuator=VelocityLag(**kw))


def _step(plant, u_r, u_l, t_end=1.0, n=201, max_step_s=2.5e-4):
    t = np.linspace(0.0, t_end, n)
    return t, replay(plant, t, np.tile([u_r, u_l], (n, 1)), max_step_s=max_step_s)


def test_a_step_is_the_first_order_lag():
    tau, u = 0.12, 9.0
    t, s = _step(_plant(tau_s=tau), u, u)
    v = R * u * (1.0 - np.exp(-t / tau))
    assert np.abs(s[:, 3] - v).max() < 1e-10 * R * u
    # the distance is the integral of v: R u (t − τ (1 − e^(−t/τ)))
    x = R * u * (t - tau * (1.0 - np.exp(-t / tau)))
    assert np.abs(s[:, 0] - x).max() < 1e-10
    assert np.abs(s[:, 1]).max() == 0.0 and np.abs(s[:, 4]).max() == 0.0


def test_an_acceleration_limit_ramps_then_lags():
    tau, u, a = 0.1, 10.0, 40.0
    t1 = (u - a * tau) / a           # the ramp ends where (u − ω)/τ falls to a
    t, s = _step(_plant(tau_s=tau, max_wheel_accel_rad_s2=a), u, u, max_step_s=1e-5, n=401)
    w = np.where(t < t1, a * t, u - a * tau * np.exp(-(t - t1) / tau))
    # RK4 is of order 2 in the one step that holds the kink of the clip: h² a / τ ~ 4e-8
    assert np.abs(s[:, 3] / R - w).max() < 1e-6
    # and it is the limit that matters: without it the wheels start 2.5 times as fast
    _, free = _step(_plant(tau_s=tau), u, u, n=401)
    k = np.searchsorted(t, 0.05)
    assert free[k, 3] / R > 1.2 * s[k, 3] / R


def test_a_turn_on_the_spot_turns_by_the_integral_of_the_lag():
    tau, u = 0.05, 6.0
    t, s = _step(_plant(tau_s=tau), u, -u)
    w_ss = R * u / L
    assert np.abs(s[:, 4] - w_ss * (1.0 - np.exp(-t / tau))).max() < 1e-10 * w_ss
    assert np.abs(s[:, 2] - w_ss * (t - tau * (1.0 - np.exp(-t / tau)))).max() < 1e-10
    assert np.abs(s[:, 3]).max() < 1e-15 and np.abs(s[:, :2]).max() < 1e-15


def _closed_loop(plant, period=0.02, duration=6.0, dist=None, substeps=8, **kw):
    controller = TrackingController(kinematic=Backstepping(), velocity=IdealVelocityLoop())
    return simulate(plant, controller, Circle(radius_m=0.5, speed_m_s=0.15), duration_s=duration,
                    control_period_s=period, substeps=substeps, disturbances=dist, **kw)


def _replay_error(plant, delay_s, substeps, period=0.02):
    """The largest gap between a closed-loop run and the fine-step replay (1/256 of the period)
    of its own commands, each given to the wheels ``delay_s`` later, over x, y, θ, v, ω."""
    r = _closed_loop(plant, substeps=substeps)
    assert r.ok
    # the commands the controller computed, as wheel speeds of the nominal geometry
    vc, wc = r.signals["v_c"], r.signals["omega_c"]
    cmd = np.column_stack([(vc + L * wc) / R, (vc - L * wc) / R])
    # the wheels get each command delay_s later: a piecewise-constant input on a merged grid
    t_k = r.t_s
    switch = t_k + delay_s
    grid = np.union1d(t_k, switch[switch < t_k[-1]])
    k = np.searchsorted(switch, grid, side="right") - 1          # the last command applied by then
    u = np.where(k[:, None] >= 0, cmd[np.clip(k, 0, None)], 0.0)
    s = replay(plant, grid, u, max_step_s=period / 256)
    at = np.searchsorted(grid, t_k)
    return max(np.abs(r.signals[key] - s[at, j]).max() for j, key in enumerate(("x", "y", "theta", "v", "omega"))), r


@pytest.mark.parametrize("delay_s", [0.04, 0.035])      # 2 periods at 50 Hz; 1.75 periods
def test_the_closed_loop_is_the_replay_of_its_commands_shifted_by_the_delay(delay_s):
    plant = _plant(tau_s=0.08, max_wheel_accel_rad_s2=30.0, transport_delay_s=delay_s)
    coarse, r = _replay_error(plant, delay_s, substeps=8)
    fine, _ = _replay_error(plant, delay_s, substeps=32)
    # the gap is the integrator's: it shrinks with the step (RK4, of order 1 to 2 where a
    # step holds a kink of the acceleration clip; measured 1.4e-5 -> 1e-6 and 9e-6 -> 1.2e-6)
    assert fine < 2e-6 and fine < coarse / 4, (coarse, fine)
    # and the delay matters: without it the robot drives another path
    r0 = _closed_loop(_plant(tau_s=0.08, max_wheel_accel_rad_s2=30.0), substeps=8)
    assert np.abs(r0.signals["x"] - r.signals["x"]).max() > 1e-3


def test_the_transport_delay_is_the_actuation_delay():
    # the actuator's delay and disturbances.delay_s are one mechanism: the same bits
    a = _closed_loop(_plant(tau_s=0.08, transport_delay_s=0.035))
    b = _closed_loop(_plant(tau_s=0.08), dist=Disturbances(delay_s=0.035))
    for key in ("x", "y", "theta", "v", "omega", "u_R"):
        assert np.array_equal(a.signals[key], b.signals[key]), key


def test_a_payload_changes_nothing():
    plant = _plant(tau_s=0.08)
    a = _closed_loop(plant)
    b = _closed_loop(plant, payload=Payload(mass_kg=2.0, time_s=2.0))
    for key in ("x", "y", "v", "omega"):
        assert np.array_equal(a.signals[key], b.signals[key]), key
    assert b.signals["mass"][-1] == pytest.approx(a.signals["mass"][-1] + 2.0)


@pytest.mark.parametrize("delay_s", [0.04, 0.035])      # the SIMD lanes; run by run
def test_the_batch_engine_gives_the_single_runs_metrics(delay_s):
    controller = TrackingController(kinematic=Backstepping(), velocity=IdealVelocityLoop())
    specs = []
    for tau in (0.05, 0.08, 0.1, 0.15):
        plant = _plant(tau_s=tau, max_wheel_accel_rad_s2=30.0, transport_delay_s=delay_s)
        specs.append(RunSpec(plant=plant, nominal_plant=plant, controller=controller,
                             trajectory=Circle(radius_m=0.5, speed_m_s=0.15), disturbances=Disturbances(),
                             sim_kwargs=dict(duration_s=4.0, control_period_s=0.02, substeps=8, mode="sampled",
                                             integrator="rk4", initial_state=None)))
    batch = simulate_batch(specs)
    for i, spec in enumerate(specs):
        single = run_metrics(spec.simulate())
        assert batch["ok"][i]
        for key in ("e_x_rms", "e_y_max", "e_theta_iae", "e_x_max", "command_limited_fraction"):
            assert batch[key][i] == single[key], (i, key)
        assert single["electrical_energy_j"] is None and single["tau_R_peak_nm"] == 0.0   # no motors modelled


@pytest.mark.parametrize("kw, field", [
    (dict(tau_s=0.0), "tau_s"), (dict(tau_s=math.nan), "tau_s"), (dict(tau_s=-1.0), "tau_s"),
    (dict(max_wheel_accel_rad_s2=0.0), "max_wheel_accel_rad_s2"),
    (dict(max_wheel_accel_rad_s2=math.nan), "max_wheel_accel_rad_s2"),
    (dict(transport_delay_s=-0.01), "transport_delay_s"), (dict(transport_delay_s=math.inf), "transport_delay_s"),
])
def test_bad_parameters_are_one_line_naming_the_field(kw, field):
    with pytest.raises(ValueError, match=field) as err:
        VelocityLag(**kw)
    assert "\n" not in str(err.value)


def test_what_it_cannot_do_is_said():
    with pytest.raises(ValueError, match="velocity_loop 'none'"):
        TrackingController(velocity=PIDVelocity()).consts(_plant())
    with pytest.raises(ValueError, match="transport_delay_s.*sampled"):
        _closed_loop(_plant(transport_delay_s=0.02), mode="continuous")
