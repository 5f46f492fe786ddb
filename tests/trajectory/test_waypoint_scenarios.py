"""Waypoint paths in scenario files: the new keys, ``duration_s = "auto"`` and its round trip
through results and sweeps, batches of separately built specs, and a sweep run from a
directory that holds another ``path.csv``."""

import csv
import dataclasses
import json
import math
import tomllib

import numpy as np
import pytest

from ddmr import Waypoints
from ddmr.cli import main
from ddmr.scenario import ScenarioError, build, load_scenario, validate_data
from ddmr.scenario.model import AUTO_SETTLING_S
from ddmr.sim.batch import METRIC_KEYS, simulate_batch

CORRIDOR = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]
GAINS = {"pid": {"kp": 20.0, "ki": 65.0, "kd": 0.05}}


def _doc(**simulation):
    return {"trajectory": {"kind": "waypoints", "points_m": CORRIDOR, "speed_m_s": 0.4},
            "controller": GAINS, "simulation": {"duration_s": "auto", **simulation}}


def test_new_keys_reach_the_trajectory():
    doc = _doc()
    doc["trajectory"].update(corner_radius_m=0.1, max_acceleration_m_s2=0.8, max_lateral_acceleration_m_s2=0.3)
    w = build(validate_data(doc)).trajectory
    assert w == Waypoints(points_m=CORRIDOR, speed_m_s=0.4, corner_radius_m=0.1, max_acceleration_m_s2=0.8,
                          max_lateral_acceleration_m_s2=0.3)
    doc["trajectory"]["corner_radius_m"] = 0.0                       # sharp corners are allowed
    assert build(validate_data(doc)).trajectory.corner_radii_m.tolist() == [0.0]
    for key, bad in (("corner_radius_m", -0.1), ("max_acceleration_m_s2", 0.0),
                     ("max_lateral_acceleration_m_s2", -1.0)):
        bad_doc = _doc()
        bad_doc["trajectory"][key] = bad
        with pytest.raises(ScenarioError, match=f"trajectory.{key}"):
            validate_data(bad_doc)


def test_auto_duration_is_the_end_of_the_path_plus_the_settling_time():
    s = validate_data(_doc())
    end = Waypoints(points_m=CORRIDOR, speed_m_s=0.4).end_time_s
    assert s.simulation.duration_s == end + AUTO_SETTLING_S
    assert build(s).sim_kwargs["duration_s"] == end + AUTO_SETTLING_S
    assert validate_data({**_doc(), "simulation": {"duration_s": 7.5}}).simulation.duration_s == 7.5
    assert validate_data({}).simulation.duration_s == 20.0                 # the default is unchanged


@pytest.mark.parametrize("trajectory, says", [
    (None, "without a valid [trajectory], the default ('sine_then_line')"),
    ({"kind": "circle"}, "trajectory.kind = 'circle'"),
    ({"kind": "line"}, "trajectory.kind = 'line'"),
    ({"kind": "figure_eight"}, "trajectory.kind = 'figure_eight'"),
    ({"kind": "sine_then_line"}, "trajectory.kind = 'sine_then_line'")])
def test_auto_needs_a_trajectory_that_ends(trajectory, says):
    doc = {"simulation": {"duration_s": "auto"}, **({"trajectory": trajectory} if trajectory else {})}
    with pytest.raises(ScenarioError) as info:
        validate_data(doc, source="s.toml")
    assert info.value.problems == [f's.toml: simulation.duration_s: "auto" needs a trajectory that ends '
                                   f'(kind = "waypoints"); {says} never ends: give the duration in seconds']


def test_a_broken_waypoint_table_is_named_first():
    doc = _doc()
    doc["trajectory"] = {"kind": "waypoints", "file": "no-such.csv"}
    with pytest.raises(ScenarioError) as info:
        validate_data(doc, source="s.toml")
    # the defaults then stand in for the broken table (so that other problems show), but that
    # the default trajectory never ends is no problem of the user's: no line about "auto" (issue 21)
    assert [p.split(": ")[1] for p in info.value.problems] == ["trajectory.file"]
    assert not any("auto" in p for p in info.value.problems)


def test_auto_is_checked_once_resolved():
    with pytest.raises(ScenarioError, match=r"control_period_s: must be <= simulation.duration_s \(.* = the "
                                            r"trajectory's end at .* s \+ 2 s\), got 50"):
        validate_data(_doc(control_period_s=50.0))
    with pytest.raises(ScenarioError, match=r"duration_s: Input should be .*'auto' \(got 'soon'\)"):
        validate_data(_doc() | {"simulation": {"duration_s": "soon"}})


def test_the_resolved_scenario_holds_the_number_and_round_trips(tmp_path, capsys):
    (tmp_path / "path.csv").write_text("x,y\n" + "".join(f"{x},{y}\n" for x, y in CORRIDOR))
    src = tmp_path / "wp.toml"
    src.write_text('[trajectory]\nkind = "waypoints"\nfile = "path.csv"\nspeed_m_s = 0.4\n'
                   '[simulation]\nduration_s = "auto"\n[output]\nfigures = false\n')
    out = tmp_path / "results"
    assert main(["run", str(src), "--out", str(out)]) == 0, capsys.readouterr().err
    original = load_scenario(src)
    stored = tomllib.loads((out / "scenario.toml").read_text())
    assert stored["simulation"]["duration_s"] == original.simulation.duration_s     # the number, not "auto"
    assert "file" not in stored["trajectory"] and stored["trajectory"]["points_m"] == CORRIDOR
    again = load_scenario(out / "scenario.toml")
    skip = {"trajectory": {"file"}}
    assert again.model_dump(exclude=skip) == original.model_dump(exclude=skip)
    assert validate_data(original.model_dump(exclude=skip)) == again           # the dump validates as is
    meta = json.loads((out / "metadata.json").read_text())
    n = round(original.simulation.duration_s / original.simulation.control_period_s)
    assert meta["samples"] == n + 1
    # the results directory reads back (report and animate check it against its scenario)
    rerun = tmp_path / "rerun"
    assert main(["run", str(out / "scenario.toml"), "--out", str(rerun)]) == 0
    assert json.loads((rerun / "metrics.json").read_text()) == json.loads((out / "metrics.json").read_text())
    # --set resolves it too
    assert load_scenario(out / "scenario.toml", ["simulation.duration_s=auto"]) == again


def test_a_batch_of_separately_built_waypoint_specs_equals_its_single_runs():
    a = build(validate_data(_doc()))
    b = build(validate_data(_doc(initial_pose=[0.0, 0.05, 0.0])))
    # a trajectory object of its own, equal by value (not the same object)
    b = dataclasses.replace(b, trajectory=Waypoints(points_m=np.array(CORRIDOR), speed_m_s=0.4))
    assert a.trajectory is not b.trajectory and a.trajectory == b.trajectory
    batch = simulate_batch([a, b], trace_every=10)
    for i, spec in enumerate((a, b)):
        alone = simulate_batch([spec], trace_every=10)
        for key in (*METRIC_KEYS, "ok"):
            assert np.array_equal(batch[key][i], alone[key][0], equal_nan=True), (i, key)
        # and the single-run engine's own log, bit for bit
        assert np.array_equal(batch["position_error_trace"][i], spec.simulate()["position_error"][::10])
    assert batch["ok"].all()


def test_a_sweep_reads_the_waypoint_file_beside_its_base(tmp_path, monkeypatch, capsys):
    here, elsewhere = tmp_path / "study", tmp_path / "elsewhere"
    here.mkdir()
    elsewhere.mkdir()
    (here / "path.csv").write_text("x,y\n" + "".join(f"{x},{y}\n" for x, y in CORRIDOR))
    (elsewhere / "path.csv").write_text("x,y\n0,0\n0,-2\n")            # a decoy in the working directory
    (here / "base.toml").write_text('[trajectory]\nkind = "waypoints"\nfile = "path.csv"\nspeed_m_s = 0.4\n'
                                    '[controller.pid]\nkp = 20.0\nki = 65.0\nkd = 0.05\n'
                                    '[simulation]\nduration_s = "auto"\n[output]\nfigures = false\n')
    (here / "s.toml").write_text('scenario = "base.toml"\nruns = 1\ncontrollers = ["pid"]\n[parameters]\n'
                                 '"simulation.duration_s" = { dist = "grid", values = ["auto", 2.0] }\n')
    monkeypatch.chdir(elsewhere)
    assert main(["sweep", str(here / "s.toml"), "--out", "sweep"]) == 0, capsys.readouterr().err
    base = tomllib.loads((elsewhere / "sweep" / "base_scenario.toml").read_text())
    assert base["trajectory"]["points_m"] == CORRIDOR
    assert base["simulation"]["duration_s"] == "auto"      # each run follows its own path
    with open(elsewhere / "sweep" / "runs.csv", newline="") as fh:
        rows = {r["simulation.duration_s"]: r for r in csv.DictReader(fh)}
    assert set(rows) == {"auto", "2.0"}
    for drawn, settings in (("auto", []), ("2.0", ["--set", "simulation.duration_s=2.0"])):
        out = elsewhere / f"run-{drawn}"
        assert main(["run", str(here / "base.toml"), *settings, "--out", str(out)]) == 0
        metrics = json.loads((out / "metrics.json").read_text())
        compared = 0
        for key in METRIC_KEYS:
            want, got = metrics.get(key), rows[drawn][key]
            if want is None:
                assert got in ("", "nan"), (drawn, key, got)
                continue
            # the batch engine against `ddmr run`: the same kernel, metric reductions that
            # agree to rounding (tests/sim/test_batch.py)
            assert float(got) == pytest.approx(want, rel=1e-9, abs=1e-12), (drawn, key)
            compared += 1
        assert compared >= 5
    assert float(rows["auto"]["e_y_rms"]) != float(rows["2.0"]["e_y_rms"])
    assert not math.isnan(float(rows["auto"]["e_x_rms"]))


def test_auto_duration_follows_each_drawn_path_in_a_sweep():
    from ddmr.sweep.run import build_runs, resolve_base
    base = {"trajectory": {"kind": "waypoints", "points_m": CORRIDOR, "speed_m_s": 0.4},
            "simulation": {"duration_s": "auto"}}
    resolved = resolve_base(base)
    assert resolved["simulation"]["duration_s"] == "auto"
    runs = build_runs(resolved, "pid", {"trajectory.speed_m_s": [0.2, 0.4]}, first=0, count=2)
    for (scenario, spec), speed in zip(runs, (0.2, 0.4)):
        end = Waypoints(points_m=CORRIDOR, speed_m_s=speed).end_time_s
        assert spec.sim_kwargs["duration_s"] == pytest.approx(end + AUTO_SETTLING_S)
    assert runs[0][1].sim_kwargs["duration_s"] > runs[1][1].sim_kwargs["duration_s"]
