"""Sweep files and draws: distributions, grids, reproducibility, application to a scenario."""

import math

import numpy as np
import pytest

from ddmr.scenario import ScenarioError, build, validate_data
from ddmr.sim.batch import simulate_batch
from ddmr.sweep import Sweep, draw, load_sweep, run_sweep, set_path


def _sweep(**params):
    return Sweep.model_validate({"scenario": "base.toml", "runs": 4000, "seed": 3, "parameters": params})


def test_distributions_have_their_moments():
    d = draw(_sweep(u={"dist": "uniform", "low": 1.0, "high": 3.0},
                    n={"dist": "normal", "mean": 5.0, "std": 0.5},
                    c={"dist": "choice", "values": [1, 2, 3, 4]},
                    f={"dist": "fixed", "value": 7.5}))
    u, n, c = np.array(d["u"]), np.array(d["n"]), np.array(d["c"])
    # 4000 draws: the sample mean's standard error is σ/√4000 ≈ 0.016 σ; 5 of them is a
    # one-in-a-million miss, and the draws are seeded so the test is deterministic anyway
    assert u.min() >= 1.0 and u.max() < 3.0
    assert abs(u.mean() - 2.0) < 5 * (2 / math.sqrt(12)) / math.sqrt(4000)
    assert abs(n.mean() - 5.0) < 5 * 0.5 / math.sqrt(4000)
    assert abs(n.std() - 0.5) < 0.05
    assert set(c.tolist()) == {1, 2, 3, 4} and abs(np.mean(c == 2) - 0.25) < 0.04
    assert d["f"] == [7.5] * 4000


def test_normal_clipping_and_seeds():
    d = draw(_sweep(n={"dist": "normal", "mean": 0.0, "std": 1.0, "min": -0.5, "max": 0.5},
                    s={"dist": "seed"}))
    assert min(d["n"]) == -0.5 and max(d["n"]) == 0.5
    assert all(0 <= s < 2**32 for s in d["s"]) and len(set(d["s"])) > 3990


def test_grid_is_a_full_factorial_with_draws_at_every_point():
    s = Sweep.model_validate({"scenario": "b.toml", "runs": 2, "parameters": {
        "a": {"dist": "grid", "values": [1, 2, 3]}, "b": {"dist": "grid", "values": ["x", "y"]},
        "r": {"dist": "uniform", "low": 0.0, "high": 1.0}}})
    d = draw(s)
    assert len(d["a"]) == 12
    assert sorted(set(zip(d["a"], d["b"]))) == [(a, b) for a in (1, 2, 3) for b in ("x", "y")]
    assert len(set(d["r"])) == 12


def test_draws_are_reproducible_and_independent_per_parameter():
    one = draw(_sweep(a={"dist": "uniform", "low": 0.0, "high": 1.0}))
    two = draw(_sweep(a={"dist": "uniform", "low": 0.0, "high": 1.0},
                      b={"dist": "normal", "mean": 0.0, "std": 1.0}))
    assert one["a"] == two["a"]           # adding b leaves a's draws alone
    assert draw(_sweep(a={"dist": "uniform", "low": 0.0, "high": 1.0}))["a"] == one["a"]


def test_set_path():
    doc = {"disturbances": {"payload": [{"mass_kg": 1.0, "time_s": 5.0}]}, "simulation": {"initial_pose": [0, 0, 0]}}
    set_path(doc, "disturbances.payload[0].mass_kg", 2.0)
    set_path(doc, "simulation.initial_pose[2]", 0.3)
    set_path(doc, "robot.chassis_mass_kg", 0.7)
    assert doc == {"disturbances": {"payload": [{"mass_kg": 2.0, "time_s": 5.0}]},
                   "simulation": {"initial_pose": [0, 0, 0.3]}, "robot": {"chassis_mass_kg": 0.7}}


@pytest.mark.parametrize("doc, match", [
    ({"scenario": "b.toml", "runs": 0}, "runs"),
    ({"scenario": "b.toml", "parameters": {"a": {"dist": "uniform", "low": 2.0, "high": 1.0}}}, "low"),
    ({"scenario": "b.toml", "parameters": {"a": {"dist": "beta"}}}, "dist"),
    ({"scenario": "b.toml", "parameters": {"a b": {"dist": "seed"}}}, "key path"),
    ({"scenario": "b.toml", "controllers": ["lqr"]}, "controllers"),
    ({"scenario": "b.toml", "runz": 3}, "runz"),
])
def test_bad_sweep_files(tmp_path, doc, match):
    import tomli_w
    (tmp_path / "b.toml").write_text("")
    (tmp_path / "s.toml").write_text(tomli_w.dumps(doc))
    with pytest.raises(ScenarioError, match=match):
        load_sweep(tmp_path / "s.toml")


def test_sweep_runs_both_controllers_on_identical_draws(tmp_path):
    base = {"simulation": {"duration_s": 4.0},
            "controller": {"pid": {"kp": 20.0, "ki": 65.0, "kd": 0.05}},
            "disturbances": {"payload": [{"mass_kg": 1.0, "time_s": 2.0}]}}
    s = Sweep.model_validate({"scenario": "b.toml", "runs": 3, "seed": 1, "parameters": {
        "disturbances.payload[0].mass_kg": {"dist": "uniform", "low": 0.0, "high": 2.0},
        "simulation.initial_pose[2]": {"dist": "grid", "values": [0.0, 0.4]}}})
    res = run_sweep(s, base, chunk_size=4)
    assert res["pid"]["ok"].shape == (6,) and res["smc"]["ok"].all()
    # run 4 rebuilt by hand from its draws, simulated alone: same metrics
    i = 4
    doc = {**base, "disturbances": {"payload": [{"mass_kg": res["draws"]["disturbances.payload[0].mass_kg"][i],
                                                 "time_s": 2.0}]},
           "simulation": {"duration_s": 4.0, "initial_pose": [0.0, 0.0, res["draws"]["simulation.initial_pose[2]"][i]]},
           "controller": {**base["controller"], "velocity_loop": "smc"}}
    alone = simulate_batch([build(validate_data(doc))])
    assert alone["e_y_rms"][0] == res["smc"]["e_y_rms"][i]
