"""NMPC (issue 12): the plan is the optimum of the documented problem (an independent scipy
solve), its limits hold at every sample, its commands are a first-order hold at its own rate,
it beats KBBC where KBBC saturates the wheels, it is reproducible, and where it cannot run
(a batch, a sweep, a rate that is not a whole number of periods) it says so in one line."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize

from ddmr.cli import main
from ddmr.control import Backstepping, NonlinearMPC, TrackingController, make_controller
from ddmr.control.nmpc import PLAN_COLUMNS
from ddmr.model.plant import Plant
from ddmr.sim.engine import simulate
from ddmr.trajectory import Circle, SineThenLine

PERIOD = 1e-3
VELOCITY = make_controller("pid", "tuned").velocity


def _run(law, *, duration_s=3.0, trajectory=None, **kw):
    return simulate(Plant(), TrackingController(kinematic=law, velocity=VELOCITY), trajectory or SineThenLine(),
                    duration_s=duration_s, mode="sampled", **kw)


def _independent_plan(law, x0, u0, ref_nodes, T, wheel):
    """The documented problem, written again in numpy and solved with SLSQP: the node commands."""
    N = law.horizon_steps
    R, L = Plant().robot.wheel_radius_m, Plant().robot.half_track_m

    def f(x, u):
        return np.array([u[0] * math.cos(x[2]), u[0] * math.sin(x[2]), u[1]])

    def poses(U):
        U = U.reshape(N, 2)
        x, ua, out = np.array(x0, float), np.array(u0, float), []
        for i in range(N):
            ub = U[i]
            um = 0.5 * (ua + ub)
            k1 = f(x, ua)
            k2 = f(x + 0.5 * T * k1, um)
            k3 = f(x + 0.5 * T * k2, um)
            k4 = f(x + T * k3, ub)
            x = x + T / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            out.append(x)
            ua = ub
        return np.array(out), U

    def cost(U):
        X, U = poses(U)
        r = ref_nodes
        w = np.ones(N)
        w[-1] = law.terminal_weight
        c = (law.q_position * ((X[:, 0] - r[:, 0]) ** 2 + (X[:, 1] - r[:, 1]) ** 2)
             + 2 * law.q_heading * (1 - np.cos(X[:, 2] - r[:, 2]))
             + law.r_v * (U[:, 0] - r[:, 3]) ** 2 + law.r_omega * (U[:, 1] - r[:, 4]) ** 2)
        return float(w @ c)

    def ineq(U):
        U = U.reshape(N, 2)
        d = np.diff(np.vstack([u0, U]), axis=0)
        lin = np.column_stack([d[:, 0], d[:, 1], U[:, 0] + L * U[:, 1], U[:, 0] - L * U[:, 1]])
        bound = np.array([law.a_v_max_m_s2 * T, law.a_omega_max_rad_s2 * T, R * wheel, R * wheel])
        return np.concatenate([(bound - lin).ravel(), (bound + lin).ravel()])      # |lin| <= bound, smooth

    guess = np.column_stack([ref_nodes[:, 3], ref_nodes[:, 4]]).ravel()
    bounds = [(-law.v_max_m_s, law.v_max_m_s), (-law.omega_max_rad_s, law.omega_max_rad_s)] * N
    res = minimize(cost, guess, method="SLSQP", bounds=bounds, constraints=[{"type": "ineq", "fun": ineq}],
                   options=dict(ftol=1e-10, maxiter=1000))
    assert res.success, res.message
    return res.x.reshape(N, 2), cost(res.x)


@pytest.mark.parametrize("x0", [[0.05, -0.1, 0.3], [-0.2, 0.15, -0.5]])
def test_the_plan_is_the_optimum_of_the_documented_problem(x0):
    # with an acceleration limit that binds (the pose is off the path): CasADi's problem and
    # a numpy transcription of the docstring solved by SLSQP reach the same plan
    law = NonlinearMPC(horizon_steps=8, a_v_max_m_s2=4.0, a_omega_max_rad_s2=12.0)
    traj = SineThenLine()
    planner = law.planner(Plant(), traj, PERIOD, 1000)
    ref = np.zeros((1001, 7 + len(PLAN_COLUMNS)))
    u0 = [0.5, 0.2]
    planner.fill(0, np.array(x0), np.array(u0), ref, 1, PERIOD)
    T = planner.T
    U_casadi = planner._w[3 * law.horizon_steps:].reshape(-1, 2)
    U_scipy, cost_scipy = _independent_plan(law, x0, u0, traj.sample(np.arange(1, 9) * T)[:, :5], T,
                                            planner.wheel)
    assert np.abs(U_casadi - U_scipy).max() < 1e-4
    assert abs(np.diff(np.vstack([u0, U_casadi])[:2, 0])[0]) == pytest.approx(4.0 * T, rel=1e-5)   # it binds
    # the plan written for the compiled law: a ramp from u0 to the first node over one solve period
    k = np.arange(planner.every + 1)
    assert np.allclose(ref[k, 7], u0[0] + (U_casadi[0, 0] - u0[0]) * k / planner.every, rtol=0, atol=1e-12)
    assert np.allclose(ref[k, 9], (U_casadi[0, 0] - u0[0]) / T, rtol=0, atol=1e-12)


def test_its_limits_hold_at_every_sample_and_bind():
    law = NonlinearMPC(v_max_m_s=1.2, omega_max_rad_s=0.8, a_v_max_m_s2=3.0, a_omega_max_rad_s2=5.0,
                       wheel_max_rad_s=13.0)
    r = _run(law, duration_s=8.0)
    assert r.ok and r.meta["planner"]["failures"] == 0
    v, w = r.signals["v_c"], r.signals["omega_c"]
    R, L = Plant().robot.wheel_radius_m, Plant().robot.half_track_m
    wheels = np.maximum(np.abs(v + L * w), np.abs(v - L * w)) / R
    checks = [(np.abs(v), 1.2), (np.abs(w), 0.8), (np.abs(np.diff(v)) / PERIOD, 3.0),
              (np.abs(np.diff(w)) / PERIOD, 5.0), (wheels, 13.0)]
    for x, bound in checks:
        assert x.max() <= bound * (1 + 1e-9)           # never beyond (rounding of the ramp aside)
        assert x.max() >= 0.98 * bound                 # and each limit binds somewhere on this path
    # the reference asks for more than these limits: v_r reaches 1.41 m/s, its wheels 14.3 rad/s
    assert np.abs(r.signals["v_r"]).max() > 1.4


def test_its_commands_are_a_first_order_hold_at_its_own_rate():
    law = NonlinearMPC(rate_hz=25.0)
    r = _run(law, duration_s=2.0)
    every = 40                                          # 1 kHz / 25 Hz
    v = r.signals["v_c"]
    kinks = np.flatnonzero(np.abs(np.diff(v, 2)) > 1e-9) + 1
    assert kinks.size > 10 and np.all(kinks % every == 0)
    stats = r.meta["planner"]
    assert stats["solves"] == 2000 // every + 1 and stats["rate_hz"] == pytest.approx(25.0)
    assert 0 < stats["solve_time_mean_s"] <= stats["solve_time_p95_s"] <= stats["solve_time_max_s"]
    assert stats["iterations_mean"] < 15               # warm-started: a few iterations a solve


def test_it_beats_kbbc_where_kbbc_saturates_the_wheels():
    # started 0.3 m off the path: KBBC's k2 v_r e_y asks for wheel speeds beyond the motors'
    # no-load speed and the supply saturates; NMPC plans within its wheel-speed limit
    init = [0.0, -0.3, 0.0, 0.0, 0.0, 0.0, 0.0]
    runs = {law.name: _run(law, duration_s=6.0, initial_state=init) for law in (Backstepping(), NonlinearMPC())}
    u_max = Plant().input_limit
    sat = {n: np.mean(np.abs(r.signals["u_R"]) >= u_max) + np.mean(np.abs(r.signals["u_L"]) >= u_max)
           for n, r in runs.items()}
    iae = {n: PERIOD * r.signals["position_error"].sum() for n, r in runs.items()}
    assert sat["kbbc"] > 0.005 and sat["nmpc"] == 0.0
    assert iae["nmpc"] < 0.6 * iae["kbbc"]
    at_2s = {n: r.signals["position_error"][2000] for n, r in runs.items()}
    assert at_2s["nmpc"] < 0.1 * at_2s["kbbc"]


def test_it_tracks_a_circle_it_starts_on_to_its_solver_tolerance():
    r = _run(NonlinearMPC(), trajectory=Circle(), duration_s=4.0,
             initial_state=[*Circle().sample(np.zeros(1))[0, :3], *Circle().sample(np.zeros(1))[0, 3:5], 0.0, 0.0])
    assert r.ok and r.signals["position_error"][2000:].max() < 1e-4


def test_the_same_run_twice_gives_the_same_bits():
    a, b = _run(NonlinearMPC(), duration_s=1.0), _run(NonlinearMPC(), duration_s=1.0)
    for key in ("x", "y", "v_c", "omega_c", "u_R"):
        assert np.array_equal(a.signals[key], b.signals[key])


@pytest.mark.parametrize("kwargs, message", [
    (dict(rate_hz=30.0), r"controller.nmpc.rate_hz: 30 Hz: 1/rate_hz must be a whole number of control periods \(0.001 s\), got 33.3333; e.g. rate_hz = 25"),
    (dict(horizon_steps=1), r"`horizon_steps` must be finite and >= 2 and <= 200 \[-\], got 1"),
    (dict(horizon_steps=2.5), r"`horizon_steps` must be a whole number"),
    (dict(v_max_m_s=-1.0), r"`v_max_m_s` must be finite and > 0"),
])
def test_bad_settings_are_one_line_errors(kwargs, message):
    with pytest.raises(ValueError, match=message):
        _run(NonlinearMPC(**kwargs), duration_s=0.1)


def test_from_a_scenario_file_and_refused_by_a_sweep(tmp_path, capsys):
    scenario = tmp_path / "nmpc.toml"
    scenario.write_text('name = "nmpc"\n[trajectory]\nkind = "circle"\n[controller]\ntracking = "nmpc"\n'
                        'velocity_loop = "computed_torque"\n[controller.nmpc]\nrate_hz = 50.0\nhorizon_steps = 10\n'
                        '[simulation]\nduration_s = 1.0\nmode = "sampled"\n[output]\nfigures = false\n')
    assert main(["run", str(scenario), "--out", str(tmp_path / "out")]) == 0
    meta = json.loads((tmp_path / "out" / "metadata.json").read_text())
    assert meta["planner"]["solves"] == 51 and meta["planner"]["failures"] == 0
    assert "NMPC solve time" in capsys.readouterr().out
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(f'scenario = "{scenario.name}"\nruns = 4\n[parameters]\n'
                     '"robot.chassis_mass_kg" = {{ dist = "uniform", low = 0.5, high = 0.8 }}\n'.replace("{{", "{")
                     .replace("}}", "}"))
    capsys.readouterr()
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "swept")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "controller.tracking: 'nmpc' runs only in the single-run engine" in err[0]
    assert not (tmp_path / "swept").exists()


@pytest.mark.parametrize("sets, message", [
    (["controller.nmpc.rate_hz=30"], "controller.nmpc.rate_hz: 30 Hz: 1/rate_hz must be a whole number"),
    (["plant.model=\"mujoco\"", "simulation.mode=\"sampled\""],
     "controller.tracking: 'nmpc' plans in Python between the compiled segments and cannot drive a MuJoCo plant"),
])
def test_a_scenario_it_cannot_run_is_one_line_and_nothing_written(tmp_path, capsys, sets, message):
    paper = Path(__file__).resolve().parents[2] / "src" / "ddmr" / "scenarios" / "paper_payload_pid.toml"
    args = ["run", str(paper), "--set", "controller.tracking=\"nmpc\""]
    for s in sets:
        args += ["--set", s]
    assert main([*args, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not (tmp_path / "out").exists()


def test_compare_with_a_sweep_runs_it_once_and_says_so(tmp_path, capsys):
    paper = Path(__file__).resolve().parents[2] / "src" / "ddmr" / "scenarios" / "paper_payload_pid.toml"
    sweep = tmp_path / "robust.toml"
    sweep.write_text('scenario = "ignored.toml"\nruns = 4\nseed = 1\n[parameters]\n'
                     '"disturbances.payload[0].mass_kg" = { dist = "uniform", low = 0.0, high = 2.0 }\n')
    out = tmp_path / "cmp"
    sets = ["simulation.duration_s=1.5", "metrics.late_after_s=1", "disturbances.payload[0].time_s=0.5",
            "simulation.mode=\"sampled\""]
    args = ["compare", str(paper), "--controllers", "nmpc+computed_torque,kbbc+computed_torque",
            "--sweep", str(sweep), "--out", str(out)]
    for s in sets:
        args += ["--set", s]
    assert main(args) == 0
    doc = json.loads((out / "ranking.json").read_text())
    by = {r["controller"]: r for r in doc["records"]}
    assert by["nmpc+computed_torque"]["sweep"] is None and by["kbbc+computed_torque"]["sweep"]["runs"] == 4
    assert by["nmpc+computed_torque"]["planner"]["solves"] == 31
    assert [r["controller"] for r in doc["records"]] == ["kbbc+computed_torque", "nmpc+computed_torque"]
    said = "nmpc+computed_torque: runs only in the single-run engine, so without the sweep"
    assert said in capsys.readouterr().err and said in doc["notes"][0]
