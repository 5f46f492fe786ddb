"""The closed-loop engine: tracking with the tuned gains, determinism, divergence detection
(at a gain predicted by hand to destabilise the sampled loop), and argument checks."""

import math

import numpy as np
import pytest

import ddmr
from ddmr import (IdealTorque, Payload, PIDGains, PIDVelocity, Plant, SineThenLine,
                  Status, TrackingController, make_controller, simulate)

# Bounds on the position error |p_r − p| of the paper's experiment (SineThenLine, 20 s, 1 kHz
# sampled controller, default plant; the transition at t = 2π ≈ 6.28 s is the last disturbance):
#  * after 10 s, both loops: below 2.5 cm, half the 5 cm threshold at which the tracker is
#    said to have "captured" the line (SPEC §4). Measured: PID 1.24 cm, SMC 0.15 mm.
#  * after 10 s for SMC, and after 15 s for both: below 1 mm, i.e. 1 % of the wheel radius,
#    or one count of a 600-count-per-turn wheel encoder (2π·0.1 m/600 ≈ 1.05 mm): below what a
#    real robot could even measure. Measured: SMC 0.15 mm after 10 s; after 15 s PID 0.37 mm,
#    SMC 8e-5 mm.
CAPTURE_M = 0.05
ENCODER_COUNT_M = 2 * math.pi * 0.10 / 600


@pytest.fixture(scope="module")
def tuned_runs():
    return {loop: simulate(Plant(), make_controller(loop, "tuned"), SineThenLine())
            for loop in ("pid", "smc")}


@pytest.mark.parametrize("loop", ["pid", "smc"])
def test_tuned_gains_track_the_paper_reference(tuned_runs, loop):
    r = tuned_runs[loop]
    assert r.ok and r.status is Status.OK and r.diverged_at_s is None
    t, err = r.t_s, r["position_error"]
    assert t.shape == (20001,) and t[-1] == pytest.approx(20.0)
    # the logged error is the distance from the reference (checked, not trusted)
    assert err == pytest.approx(np.hypot(r["x_r"] - r["x"], r["y_r"] - r["y"]), abs=1e-15)
    assert np.max(err[t >= 10.0]) < CAPTURE_M / 2, np.max(err[t >= 10.0])
    assert np.max(err[t >= 15.0]) < ENCODER_COUNT_M, np.max(err[t >= 15.0])
    if loop == "smc":
        assert np.max(err[t >= 10.0]) < ENCODER_COUNT_M, np.max(err[t >= 10.0])
    # the robot really ran the course (not a vacuous pass): it ends 20 m down the x axis
    assert r["x"][-1] == pytest.approx(20.0, abs=0.01)


@pytest.mark.parametrize("loop", ["pid", "smc"])
def test_logged_signals_consistent_with_physics(tuned_runs, loop):
    """Independent checks on the log: the reference columns are the trajectory's own
    samples; wheel torques are N K_t i; wheel voltages stay within ±12 V; the pose obeys
    the kinematics (ẋ = v cos θ by the trapezoid rule, to O(T²))."""
    r = tuned_runs[loop]
    ref = SineThenLine().sample(r.t_s)
    for j, name in enumerate(("x_r", "y_r", "theta_r", "v_r", "omega_r")):
        assert np.array_equal(r[name], ref[:, j])
    assert r["tau_R"] == pytest.approx(30 * 0.0116 * r["i_R"], rel=1e-14, abs=1e-15)
    assert np.max(np.abs(r["u_R"])) <= 12.0 and np.max(np.abs(r["u_L"])) <= 12.0
    dt = np.diff(r.t_s)
    xdot = r["v"] * np.cos(r["theta"])
    x_trap = r["x"][0] + np.concatenate([[0.0], np.cumsum(0.5 * (xdot[1:] + xdot[:-1]) * dt)])
    # trapezoid error ~ T²/12 ∫|d²ẋ/dt²| dt with T = 1 ms; measured 3.5e-6 m (PID) and
    # 3.3e-6 m (SMC) over 20 s, mostly from the start-up transient; 5e-5 m asserted
    assert np.max(np.abs(x_trap - r["x"])) < 5e-5


@pytest.mark.parametrize("loop", ["pid", "smc"])
def test_runs_are_bit_identical(loop):
    kw = dict(duration_s=3.0, payload=Payload(mass_kg=1.0, time_s=1.0))
    a = simulate(Plant(), make_controller(loop, "tuned"), SineThenLine(), **kw)
    b = simulate(Plant(), make_controller(loop, "tuned"), SineThenLine(), **kw)
    assert a.signals.keys() == b.signals.keys()
    for name in a.signals:
        assert np.array_equal(a[name], b[name], equal_nan=True), name
    assert np.array_equal(a.t_s, b.t_s)


def _omega_critical_gain(period_s, m_w=0.027885, r=0.10, l=0.275):
    """Sampled proportional ω loop on an ideal-torque plant: ω̇ = L u_2/(R M_ω), held for T,
    gives ω_{k+1} = (1 − T g) ω_k + ... with g = L kp/(R M_ω). Unstable when T g > 2, i.e.
    kp > kp* = 2 R M_ω / (L T) = 20.3 at 1 kHz (by hand, linearised; the m_c d ω v term and
    the outer loop are slow next to this 1 ms mode)."""
    return 2 * r * m_w / (l * period_s)


@pytest.mark.parametrize("factor, diverges", [(0.8, False), (1.25, True), (3.0, True)])
def test_divergence_at_predicted_gain(factor, diverges):
    kp = factor * _omega_critical_gain(1e-3)
    ctrl = TrackingController(velocity=PIDVelocity(linear=PIDGains(kp=5.0), angular=PIDGains(kp=kp)))
    plant = Plant(actuator=IdealTorque(torque_limit_nm=1e6))      # no saturation to hide it
    r = simulate(plant, ctrl, ddmr.Line(), duration_s=2.0, initial_state=[0.0, 0.1, 0.0, 0.0, 0.0])
    if not diverges:
        assert r.ok and r.diverged_at_s is None
        # and it converges to the line (measured 1.4 mm left of the 0.1 m offset after 2 s)
        assert r["position_error"][-1] < 1e-2
        return
    assert r.status is Status.DIVERGED and not r.ok
    assert r.diverged_at_s is not None and math.isfinite(r.diverged_at_s)
    # the log stops at the last sample before the blow-up, within the run
    assert 0.0 <= r.diverged_at_s < 2.0
    assert r.t_s[-1] == r.diverged_at_s and len(r.t_s) < 2001
    assert np.all(np.isfinite(r["omega"]))
    # the oscillation grows by |1 − T g| = 2 f − 1 per sample: it has reached the ±500 rad/s
    # bound within a few dozen samples (from a 0.1 m lateral offset)
    assert r.diverged_at_s < 0.1
    assert np.max(np.abs(r["omega"])) > 50.0


def test_divergence_with_absurd_gain():
    """The brief's 'silly gain': kp = 1e6 on an (effectively unlimited) torque plant."""
    g = PIDGains(kp=1e6)
    r = simulate(Plant(actuator=IdealTorque(torque_limit_nm=1e9)),
                 TrackingController(velocity=PIDVelocity(linear=g, angular=g)), SineThenLine(),
                 duration_s=1.0)
    assert r.status is Status.DIVERGED
    assert r.diverged_at_s is not None and math.isfinite(r.diverged_at_s)


# ------------------------------------------------------------------ arguments -------------

PLANT, CTRL, TRAJ = Plant(), make_controller("pid", "tuned"), SineThenLine()


@pytest.mark.parametrize("kwargs, match", [
    (dict(duration_s=-1.0), "duration_s"),
    (dict(duration_s=0.0), "duration_s"),
    (dict(duration_s=math.nan), "duration_s"),
    (dict(control_period_s=0.0), "control_period_s"),
    (dict(duration_s=0.5, control_period_s=1.0), "control_period_s"),
    (dict(mode="hybrid"), "mode"),
    (dict(integrator="rk45"), "integrator"),
    (dict(substeps=0), "substeps"),
    (dict(substeps=2.0), "substeps"),
    (dict(substeps=True), "substeps"),
    (dict(control_period_s=0.01), "control_period_s"),           # > the 5 ms filter, sampled
    (dict(initial_state=[0.0, 0.0, 0.0]), "initial_state"),
    (dict(initial_state=[0.0] * 6 + [math.inf]), "initial_state"),
])
def test_simulate_rejects_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        simulate(PLANT, CTRL, TRAJ, **kwargs)


def test_simulate_rejects_bad_types():
    with pytest.raises(TypeError, match="plant"):
        simulate("robot", CTRL, TRAJ)
    with pytest.raises(TypeError, match="controller"):
        simulate(PLANT, PIDVelocity(), TRAJ)
    with pytest.raises(TypeError, match="trajectory"):
        simulate(PLANT, CTRL, np.zeros(3))
    with pytest.raises(TypeError, match="payload"):
        simulate(PLANT, CTRL, TRAJ, duration_s=0.1, payload=1.0)
    with pytest.raises(ValueError, match="nominal_plant"):
        simulate(PLANT, CTRL, TRAJ, duration_s=0.1, nominal_plant=Plant(actuator=IdealTorque()))


def test_continuous_mode_allows_long_control_period():
    """In continuous mode the control period is only the logging interval."""
    r = simulate(PLANT, CTRL, TRAJ, duration_s=0.1, control_period_s=0.01, substeps=40,
                 mode="continuous")
    assert r.ok and r.t_s.shape == (11,)


def test_sampled_mode_rejects_anti_windup_faster_than_the_sample_period():
    """Forward-Euler back-calculation with T_t = 0.4 ms at T = 1 ms is unstable (|1 − T/T_t| > 1):
    found diverging at 1.7 s before the check existed, so it must be refused up front."""
    g = PIDGains(kp=95.0, ki=65.0, kd=0.25)
    ctrl = TrackingController(velocity=PIDVelocity(linear=g, angular=g, tracking_time_s=4e-4))
    with pytest.raises(ValueError, match="control_period_s"):
        simulate(PLANT, ctrl, TRAJ, duration_s=1.0)
    assert simulate(PLANT, ctrl, TRAJ, duration_s=0.2, mode="continuous").ok
