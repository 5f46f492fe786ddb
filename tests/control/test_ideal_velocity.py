"""``velocity_loop = "none"`` on ideal velocity-controlled wheels (issue 12): the run is the
kinematic closed loop (an independent scipy solve of unicycle + KBBC), a sampled run moves
on the exact arcs of its held commands, a wheel-radius mismatch shows as the ratio of the
speeds, and a loop or an actuator without its partner is one line."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from ddmr.cli import main
from ddmr.control import Backstepping, IdealVelocityLoop, PIDVelocity, Ramsete, TrackingController
from ddmr.model.params import RobotParams
from ddmr.model.plant import IdealVelocity, Plant
from ddmr.sim.engine import simulate
from ddmr.trajectory import SineThenLine

IDEAL = Plant(actuator=IdealVelocity())
PAPER = Path(__file__).resolve().parents[2] / "src" / "ddmr" / "scenarios" / "paper_payload_pid.toml"


def _run(law=Backstepping(), plant=IDEAL, **kw):
    kw = {"duration_s": 4.0, "initial_state": [0.0, -0.1, 0.2, 0.0, 0.0], **kw}
    return simulate(plant, TrackingController(kinematic=law, velocity=IdealVelocityLoop()), SineThenLine(),
                    nominal_plant=IDEAL, **kw)


def test_a_continuous_run_is_the_kinematic_closed_loop(unicycle_ivp):
    # unicycle + KBBC (SPEC §3.1), written again here and solved by scipy to 1e-12
    traj, (k1, k2, k3) = SineThenLine(), (1.5, 100.0, 25.0)

    r = _run(mode="continuous", substeps=8, duration_s=3.0)
    ref = unicycle_ivp(traj, lambda ex, ey, eth, vr, wr: (vr * math.cos(eth) + k1 * ex,
                                                          wr + k2 * vr * ey + k3 * vr * math.sin(eth)),
                       (0.0, -0.1, 0.2), r.t_s)
    for j, key in enumerate(("x", "y", "theta")):
        assert np.abs(r.signals[key] - ref[j]).max() < 1e-8, key
    # the robot moves at the commands: v and ω are v_c and ω_c (to a rounding)
    assert np.abs(r.signals["v"] - r.signals["v_c"]).max() < 1e-12
    assert np.abs(r.signals["omega"] - r.signals["omega_c"]).max() < 1e-12


def test_a_sampled_run_moves_on_the_exact_arcs_of_its_held_commands():
    r = _run(law=Ramsete(), mode="sampled", substeps=4, control_period_s=0.01)
    x, y, th, v, w = (r.signals[k] for k in ("x", "y", "theta", "v", "omega"))
    h = 0.01
    # the arc of (v_k, ω_k) held over [t_k, t_k+1), in closed form
    safe = np.where(np.abs(w) > 1e-12, w, 1.0)
    dx = np.where(np.abs(w) > 1e-12, v / safe * (np.sin(th + w * h) - np.sin(th)), v * h * np.cos(th))
    dy = np.where(np.abs(w) > 1e-12, -v / safe * (np.cos(th + w * h) - np.cos(th)), v * h * np.sin(th))
    assert np.abs(x[1:] - (x[:-1] + dx[:-1])).max() < 1e-10     # RK4 with 4 steps, on an arc
    assert np.abs(y[1:] - (y[:-1] + dy[:-1])).max() < 1e-10
    assert np.abs(th[1:] - (th[:-1] + w[:-1] * h)).max() < 1e-13
    assert np.array_equal(r.signals["electrical_energy"], np.zeros_like(x))
    assert np.array_equal(r.signals["tau_R"], np.zeros_like(x))
    # the wheel commands are the nominal unicycle's: ω_R,L = (v ± L ω)/R
    R, L = IDEAL.robot.wheel_radius_m, IDEAL.robot.half_track_m
    assert np.allclose(r.signals["u_R"], (r.signals["v_c"] + L * r.signals["omega_c"]) / R, rtol=1e-12, atol=1e-12)


def test_a_wheel_radius_mismatch_shows_as_the_ratio_of_the_speeds():
    real = Plant(robot=RobotParams(wheel_radius_m=0.11), actuator=IdealVelocity())
    r = _run(plant=real, mode="sampled")
    moving = np.abs(r.signals["v_c"]) > 0.1
    assert np.allclose(r.signals["v"][moving] / r.signals["v_c"][moving], 1.1, rtol=1e-12)


def test_each_needs_the_other():
    with pytest.raises(ValueError, match="velocity_loop 'none' .* set actuator.kind = \"velocity\""):
        simulate(Plant(), TrackingController(velocity=IdealVelocityLoop()), SineThenLine(), duration_s=0.1)
    with pytest.raises(ValueError, match="take wheel-speed commands from velocity_loop 'none', not from 'pid'"):
        simulate(IDEAL, TrackingController(velocity=PIDVelocity()), SineThenLine(), duration_s=0.1)


@pytest.mark.parametrize("sets, message", [
    (["controller.velocity_loop=\"none\""], "controller.velocity_loop: 'none' (ideal velocity tracking) needs "
                                            "actuator.kind = \"velocity\""),
    (["actuator.kind=\"velocity\""], "needs velocity_loop = 'none' (got velocity_loop = 'pid'"),
])
def test_a_scenario_with_one_and_not_the_other_is_one_line(tmp_path, capsys, sets, message):
    args = ["run", str(PAPER)] + [a for s in sets for a in ("--set", s)] + ["--out", str(tmp_path / "o")]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not (tmp_path / "o").exists()


def test_from_a_scenario_file(tmp_path):
    out = tmp_path / "ideal"
    assert main(["run", str(PAPER), "--set", "controller.velocity_loop=\"none\"", "--set", "actuator.kind=\"velocity\"",
                 "--set", "simulation.duration_s=2", "--set", "disturbances.payload[0].time_s=1",
                 "--set", "simulation.mode=\"sampled\"", "--set",
                 "output.figures=[\"wheels\"]", "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "ok" and metrics["supply_saturated_fraction"] == 0.0
    assert (out / "figures" / "wheels.png").exists()
