"""The shipped robots that are not the paper's (examples/robots): they validate without a
warning, and every drivetrain key they show reaches the plant."""

from pathlib import Path

import pytest

from ddmr.cli import main
from ddmr.scenario import build
from ddmr.scenario.load import load_scenario

ROBOTS = sorted((Path(__file__).resolve().parents[1] / "examples" / "robots").glob("*.toml"))


DC_ROBOTS = [p for p in ROBOTS if p.name != "cmd_vel_50hz.toml"]


def test_there_are_three():
    assert [p.name for p in ROBOTS] == ["cmd_vel_50hz.toml", "turtlebot3_50hz.toml", "warehouse_50kg.toml"]


@pytest.mark.parametrize("path", ROBOTS, ids=lambda p: p.stem)
def test_validates_without_warnings(path, capsys):
    assert main(["validate", str(path)]) == 0
    out, err = capsys.readouterr()
    assert out == f"{path}: ok\n" and err == ""


@pytest.mark.parametrize("path", DC_ROBOTS, ids=lambda p: p.stem)
def test_the_drivetrain_reaches_the_plant(path):
    s = load_scenario(path)
    c = build(s).plant.consts()
    assert c.i_max == s.motors.current_limit_a and c.R_s == s.supply.internal_resistance_ohm
    assert c.eta == s.motors.gear_efficiency < 1.0
    assert c.regen == (1.0 if s.supply.regeneration else 0.0)


def test_the_lagging_wheels_reach_the_plant():
    s = load_scenario(ROBOTS[0])
    spec = build(s)
    c, a = spec.plant.consts(), spec.plant.actuator
    assert (c.tau_s, c.a_max) == (s.actuator.tau_s, s.actuator.max_wheel_accel_rad_s2) == (0.12, 40.0)
    assert a.transport_delay_s == 0.03 and spec.plant.takes_wheel_speeds and not spec.plant.is_dc
    # the transport delay is the engines' actuation delay: 1.5 periods of 20 ms
    whole, timing = spec.disturbances.timing(0.02, a.transport_delay_s)
    assert whole == 1 and timing[0] == pytest.approx(0.5)
