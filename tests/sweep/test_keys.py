"""One key-path grammar for `ddmr run --set KEY=VALUE` and sweep keys, indices included,
with the same rules both ways (ddmr.scenario.keys)."""

import pytest

from ddmr.cli import main
from ddmr.scenario import ScenarioError, load_scenario
from ddmr.scenario.keys import KeyPathError, format_key, parse_key, set_key
from ddmr.sweep import Sweep, draw
from ddmr.sweep.run import build_runs, resolve_base

FILE = """[simulation]
duration_s = 1.0
[[disturbances.payload]]
mass_kg = 1.0
time_s = 0.5
"""


@pytest.mark.parametrize("text, parts", [
    ("robot.chassis_mass_kg", ("robot", "chassis_mass_kg")),
    ("disturbances.payload[0].mass_kg", ("disturbances", "payload", 0, "mass_kg")),
    ("simulation.initial_pose[2]", ("simulation", "initial_pose", 2)),
    ("trajectory.points_m[1][0]", ("trajectory", "points_m", 1, 0)),
])
def test_parse_and_format_are_inverse(text, parts):
    assert parse_key(text) == parts
    assert format_key(parts) == text


@pytest.mark.parametrize("text", ["", "a..b", ".a", "a.", "a b", "a[0", "a[-1]", "a[x]", "1a", "a.[0]",
                                  "a[0]b", "robot.mass-kg", "a[\u0661]", 3, None])
def test_malformed_key_paths_are_refused(text):
    with pytest.raises(KeyPathError, match="not a key path"):
        parse_key(text)


def test_set_key_creates_tables_fills_lists_from_defaults_and_never_lengthens_a_list():
    defaults = {"simulation": {"initial_pose": [0.0, 0.0, 0.0]}, "disturbances": {"payload": []}}
    doc = {"disturbances": {"payload": [{"mass_kg": 1.0}]}}
    set_key(doc, parse_key("simulation.initial_pose[2]"), 0.5, defaults=defaults)
    set_key(doc, parse_key("disturbances.payload[0].mass_kg"), 2.0, defaults=defaults)
    set_key(doc, parse_key("robot.chassis_mass_kg"), 0.7, defaults=defaults)
    assert doc == {"disturbances": {"payload": [{"mass_kg": 2.0}]}, "simulation": {"initial_pose": [0.0, 0.0, 0.5]},
                   "robot": {"chassis_mass_kg": 0.7}}
    assert defaults["simulation"]["initial_pose"] == [0.0, 0.0, 0.0]      # the defaults are copied, not changed
    for key, message in [
        ("disturbances.payload[1].mass_kg", "disturbances.payload has no entry [1] (it has 1 entry, [0])"),
        ("robot.chassis_mass_kg.x", "robot.chassis_mass_kg is a number, not a table, so it has no key 'x'"),
        ("robot[0]", "robot is a table, not a list, so it has no entry [0]"),
        ("trajectory.points_m[0][0]", "there is no list trajectory.points_m to index"),
    ]:
        with pytest.raises(KeyPathError) as info:
            set_key(doc, parse_key(key), 1.0, defaults=defaults)
        assert str(info.value).startswith(f"{key}: {message}"), str(info.value)


# ---------------------------------------------------------------- --set, as `ddmr run` reads it

@pytest.fixture
def scenario(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(FILE)
    return path


def test_set_takes_indices(scenario):
    s = load_scenario(scenario, ["disturbances.payload[0].mass_kg=2", "simulation.initial_pose[2]=0.5"])
    assert s.disturbances.payload[0].mass_kg == 2.0
    assert s.simulation.initial_pose == (0.0, 0.0, 0.5)     # no initial_pose in the file: the default's entry


def test_set_on_a_file_without_trajectory_applies_to_the_default_trajectory(scenario):
    s = load_scenario(scenario, ["trajectory.x_speed_m_s=1000"])
    assert s.trajectory.kind == "sine_then_line" and s.trajectory.x_speed_m_s == 1000.0
    with pytest.raises(ScenarioError) as info:
        load_scenario(scenario, ["trajectory.radius_m=3"])
    assert info.value.problems == ["--set trajectory.radius_m=3: trajectory.radius_m: unknown key (check its "
                                   "spelling; `ddmr schema` lists every key); trajectory.kind is 'sine_then_line'"]
    s = load_scenario(scenario, ["trajectory.kind=circle", "trajectory.radius_m=3"])
    assert s.trajectory.kind == "circle" and s.trajectory.radius_m == 3.0


@pytest.mark.parametrize("override, problem", [
    ("disturbances.payload[5].mass_kg=2",
     "--set disturbances.payload[5].mass_kg=2: disturbances.payload[5].mass_kg: disturbances.payload has no entry "
     "[5] (it has 1 entry, [0]); an index only addresses an entry that exists"),
    ("simulation.initial_pose[3]=1", "--set simulation.initial_pose[3]=1: simulation.initial_pose[3]: "
     "simulation.initial_pose has no entry [3] (it has 3 entries, [0] to [2])"),
    ("controller.pid.kp=-1", "--set controller.pid.kp=-1: controller.pid.kp: Input should be greater than or equal "
     "to 0 (got -1)"),
    ("robot.chassis_mas_kg=1", "--set robot.chassis_mas_kg=1: robot.chassis_mas_kg: unknown key"),
    ("simulation.control_period_s=5", "--set simulation.control_period_s=5: simulation.control_period_s: must be "
     "<= simulation.duration_s (1.0), got 5.0"),
    ("a..b=1", "--set a..b=1: not a key path: 'a..b'"),
    ("controller.pid", "--set controller.pid: expected KEY=VALUE"),
])
def test_set_problems_are_labelled_with_the_override(scenario, override, problem):
    with pytest.raises(ScenarioError) as info:
        load_scenario(scenario, [override])
    assert len(info.value.problems) == 1 and info.value.problems[0].startswith(problem), info.value.problems
    assert str(scenario) not in info.value.problems[0]


def test_the_file_s_own_problems_keep_its_name(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("[robot]\nchassis_mass_kg = -1.0\n")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, ["controller.pid.kp=50"])
    assert info.value.problems == [f"{path}: robot.chassis_mass_kg: Input should be greater than 0 (got -1.0)"]


def test_run_set_with_an_index_from_the_command_line(scenario, tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", str(scenario), "--out", str(out), "--set", "disturbances.payload[9].mass_kg=2",
                 "--set", "output.figures=false"]) == 2
    assert capsys.readouterr().err == ("ddmr: error: --set disturbances.payload[9].mass_kg=2: "
                                       "disturbances.payload[9].mass_kg: disturbances.payload has no entry [9] (it "
                                       "has 1 entry, [0]); an index only addresses an entry that exists\n")
    assert not out.exists()


# ---------------------------------------------------------------- the same keys in a sweep

def _runs(doc_text, key, values):
    import tomllib
    resolved = resolve_base(tomllib.loads(doc_text))
    return build_runs(resolved, "pid", {key: values}, first=0, count=len(values))


def test_sweep_keys_follow_the_same_rules_as_set(scenario):
    # what --set does to a file, a sweep key does to the resolved base: the same scenario
    for key, value in [("disturbances.payload[0].mass_kg", 2.0), ("simulation.initial_pose[2]", 0.5),
                       ("trajectory.x_speed_m_s", 1000.0)]:
        (swept, _), = _runs(FILE, key, [value])
        assert swept == load_scenario(scenario, [f"{key}={value}", "controller.velocity_loop=pid"]), key
    with pytest.raises(KeyPathError, match=r"disturbances.payload has no entry \[5\] \(it has 1 entry, \[0\]\)"):
        _runs(FILE, "disturbances.payload[5].mass_kg", [2.0])


def test_sweep_and_set_share_the_parser():
    s = Sweep.model_validate({"scenario": "b.toml", "runs": 2, "parameters": {
        "simulation.initial_pose[2]": {"dist": "grid", "values": [0.1, 0.2]}}})
    assert draw(s) == {"simulation.initial_pose[2]": [0.1, 0.1, 0.2, 0.2]}
    with pytest.raises(ValueError, match="not a key path"):
        Sweep.model_validate({"scenario": "b.toml", "parameters": {"a[-1]": {"dist": "seed"}}})
