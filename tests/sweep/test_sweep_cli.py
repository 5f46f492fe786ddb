"""`ddmr sweep`: end to end, resume after an interruption gives the identical result."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from ddmr.cli import main

BASE = """[simulation]
duration_s = 3.0
[controller.pid]
kp = 20.0
ki = 65.0
kd = 0.05
[[disturbances.payload]]
mass_kg = 1.0
time_s = 1.0
"""
SWEEP = """scenario = "base.toml"
runs = {runs}
seed = 11
[parameters]
"disturbances.payload[0].mass_kg" = {{ dist = "uniform", low = 0.0, high = 2.0 }}
"simulation.initial_pose[2]" = {{ dist = "grid", values = [0.0, 0.3] }}
"""


def _files(tmp_path, runs=6):
    (tmp_path / "base.toml").write_text(BASE)
    (tmp_path / "sweep.toml").write_text(SWEEP.format(runs=runs))
    return tmp_path / "sweep.toml"


def test_sweep_end_to_end(tmp_path, capsys):
    sweep = _files(tmp_path)
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "out"), "--chunk-size", "5"]) == 0
    out = tmp_path / "out"
    assert json.loads((out / "metadata.json").read_text())["status"] == "complete"
    rows = (out / "runs.csv").read_text().splitlines()
    assert len(rows) == 1 + 2 * 12                        # 6 draws x 2 grid points x 2 loops
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) == {"pid", "smc"} and summary["pid"]["runs"] == 12
    assert (out / "figures" / "dist_e_y_rms.png").exists()
    assert "captured" in capsys.readouterr().out


def test_resume_finishes_only_what_is_missing_and_matches(tmp_path, capsys):
    sweep = _files(tmp_path)
    full, part = tmp_path / "full", tmp_path / "part"
    assert main(["sweep", str(sweep), "--out", str(full), "--chunk-size", "4"]) == 0
    assert main(["sweep", str(sweep), "--out", str(part), "--chunk-size", "4"]) == 0
    chunks = sorted((part / "chunks").iterdir())
    for c in chunks[1::2]:                                # lose half the chunks
        c.unlink()
    (part / "metadata.json").unlink()
    assert main(["sweep", "--resume", str(part), "--chunk-size", "4"]) == 0
    assert "12 runs simulated" in capsys.readouterr().out
    assert (part / "runs.csv").read_bytes() == (full / "runs.csv").read_bytes()


def test_killed_sweep_resumes_to_the_uninterrupted_result(tmp_path):
    sweep = _files(tmp_path, runs=60)
    full, killed = tmp_path / "full", tmp_path / "killed"
    assert main(["sweep", str(sweep), "--out", str(full), "--chunk-size", "8"]) == 0
    proc = subprocess.Popen([sys.executable, "-m", "ddmr.cli", "sweep", str(sweep), "--out", str(killed),
                             "--chunk-size", "8"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while time.time() < deadline and len(list((killed / "chunks").glob("*.npz")) if killed.exists() else []) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (killed / "metadata.json").exists()        # nothing claims to be complete
    n_chunks = len(list((killed / "chunks").glob("*.npz")))
    assert 2 <= n_chunks < 30
    assert main(["sweep", "--resume", str(killed), "--chunk-size", "8"]) == 0
    assert (killed / "runs.csv").read_bytes() == (full / "runs.csv").read_bytes()


@pytest.mark.parametrize("args, message", [
    (["sweep"], "give SWEEP.toml and --out DIR"),
    (["sweep", "--resume", "nowhere"], "not a sweep directory"),
])
def test_sweep_usage_errors(tmp_path, capsys, args, message):
    os.chdir(tmp_path)
    assert main(args) == 2
    assert message in capsys.readouterr().err


def test_sweep_refuses_an_existing_directory(tmp_path, capsys):
    sweep = _files(tmp_path)
    (tmp_path / "out").mkdir()
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "out")]) == 2
    assert "use --resume" in capsys.readouterr().err


def test_dask_engine_gives_the_local_result_bit_for_bit(tmp_path, capsys):
    distributed = pytest.importorskip("dask.distributed")
    sweep = _files(tmp_path)
    local, remote = tmp_path / "local", tmp_path / "dask"
    assert main(["sweep", str(sweep), "--out", str(local), "--chunk-size", "5"]) == 0
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        assert main(["sweep", str(sweep), "--out", str(remote), "--chunk-size", "5",
                     "--engine", "dask", "--scheduler", cluster.scheduler_address]) == 0
    assert (remote / "runs.csv").read_bytes() == (local / "runs.csv").read_bytes()


def test_dask_engine_needs_a_scheduler(tmp_path, capsys):
    sweep = _files(tmp_path)
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "o"), "--engine", "dask"]) == 2
    assert "--scheduler" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_an_invalid_drawn_value_is_a_one_line_error(tmp_path, capsys):
    (tmp_path / "base.toml").write_text(BASE)
    (tmp_path / "sweep.toml").write_text('scenario = "base.toml"\nruns = 50\n[parameters]\n'
                                         '"robot.chassis_mass_kg" = { dist = "normal", mean = 0.0, std = 1.0 }\n')
    assert main(["sweep", str(tmp_path / "sweep.toml"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "robot.chassis_mass_kg: Input should be greater than 0" in err and "drawn values" in err
    assert "Traceback" not in err
    assert not (tmp_path / "o" / "metadata.json").exists()
