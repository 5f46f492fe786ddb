"""The MuJoCo plant from the command line: a run reports how far the wheels slipped, a sweep
refuses it in one line, and `ddmr plant --model mujoco` replays inputs close to the reduced
model where the wheels can transmit them."""

import csv
import json

import numpy as np
import pytest

from ddmr.cli import main

pytest.importorskip("mujoco")

SCENARIO = """
[simulation]
mode = "sampled"
duration_s = 1.0

[controller.pid]
kp = 20.0
ki = 65.0
kd = 0.05

[plant]
model = "mujoco"
friction = 2.0
"""


def test_run_reports_the_slip(tmp_path, capsys):
    (tmp_path / "s.toml").write_text(SCENARIO)
    assert main(["run", str(tmp_path / "s.toml"), "--out", str(tmp_path / "out")]) == 0, capsys.readouterr().err
    meta = json.loads((tmp_path / "out" / "metadata.json").read_text())
    assert meta["backend"]["model"] == "MujocoPlant" and meta["backend"]["slip_m"] >= 0.0
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["status"] == "ok"


def test_a_sweep_refuses_it_in_one_line(tmp_path, capsys):
    (tmp_path / "s.toml").write_text(SCENARIO)
    (tmp_path / "w.toml").write_text('scenario = "s.toml"\nruns = 2\ncontrollers = ["pid"]\n')
    assert main(["sweep", str(tmp_path / "w.toml"), "--out", str(tmp_path / "sw")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "plant.model" in err[0] and "single-run engine" in err[0], err
    assert not (tmp_path / "sw").exists()


def _read(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return np.array([[float(r[k]) for k in ("x", "y", "theta")] for r in rows])


def test_plant_replay_agrees_with_the_reduced_model_when_the_wheels_grip(tmp_path, capsys):
    t = np.arange(0.0, 1.0001, 1e-3)
    u_r = 2.0 + 0.5 * np.sin(2 * np.pi * t)       # gentle: within what friction 1 transmits
    lines = ["t,u_R,u_L"] + [f"{a:.6g},{b:.6g},{c:.6g}" for a, b, c in zip(t, u_r, 2.0 - 0.5 * np.sin(2 * np.pi * t))]
    (tmp_path / "in.csv").write_text("\n".join(lines) + "\n")
    assert main(["plant", "--inputs", str(tmp_path / "in.csv"), "--out", str(tmp_path / "m.csv"),
                 "--model", "mujoco"]) == 0, capsys.readouterr().err
    assert "slipped" in capsys.readouterr().out
    assert main(["plant", "--inputs", str(tmp_path / "in.csv"), "--out", str(tmp_path / "r.csv")]) == 0
    mj, reduced = _read(tmp_path / "m.csv"), _read(tmp_path / "r.csv")
    assert np.max(np.abs(mj[:, :2] - reduced[:, :2])) < 1e-3          # 1 mm over the second
    assert np.max(np.abs(mj[:, :2] - reduced[:, :2])) > 0.0           # and it is another model
