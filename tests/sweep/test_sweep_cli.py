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


def test_an_earlier_sweep_is_resumed_or_replaced_never_silently_reused(tmp_path, capsys):
    sweep = _files(tmp_path)
    out = tmp_path / "out"
    out.mkdir()                                           # an empty directory is used
    assert main(["sweep", str(sweep), "--out", str(out), "--chunk-size", "5"]) == 0
    first = (out / "runs.csv").read_bytes()
    capsys.readouterr()
    assert main(["sweep", str(sweep), "--out", str(out)]) == 2
    assert capsys.readouterr().err == (f"ddmr: error: --out {out}: holds an earlier sweep (complete); use --resume "
                                       f"{out} to finish it, or --force to replace it, or choose a new directory\n")
    (out / "metadata.json").unlink()
    assert main(["sweep", str(sweep), "--out", str(out)]) == 2
    assert "holds an earlier sweep (not finished); use --resume" in capsys.readouterr().err
    assert main(["sweep", str(sweep), "--out", str(out), "--force", "--chunk-size", "7"]) == 0
    assert f"replaced {out}/" in capsys.readouterr().out
    assert (out / "runs.csv").read_bytes() == first      # the chunk size changes nothing
    assert json.loads((out / "fingerprint.json").read_text())["chunk_size"] == 7
    assert sorted(p.name for p in tmp_path.iterdir()) == ["base.toml", "out", "sweep.toml"]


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


def test_an_invalid_drawn_value_is_a_one_line_error_before_anything_is_written(tmp_path, capsys):
    (tmp_path / "base.toml").write_text(BASE)
    (tmp_path / "sweep.toml").write_text('scenario = "base.toml"\nruns = 50\n[parameters]\n'
                                         '"robot.chassis_mass_kg" = { dist = "normal", mean = 0.0, std = 1.0 }\n')
    assert main(["sweep", str(tmp_path / "sweep.toml"), "--out", str(tmp_path / "o")]) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert all(line.startswith(f"ddmr: error: {tmp_path / 'sweep.toml'}: ") for line in lines)
    assert "robot.chassis_mass_kg: Input should be greater than 0" in lines[0] and "draw " in lines[0]
    assert len(lines) == 11 and lines[-1].endswith("of 50 are invalid)")
    assert "Traceback" not in captured.err and captured.out == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["base.toml", "sweep.toml"]   # nothing left
    # fixed, the same command runs (there is no stored broken copy to resume)
    (tmp_path / "sweep.toml").write_text('scenario = "base.toml"\nruns = 3\n[parameters]\n'
                                         '"robot.chassis_mass_kg" = { dist = "normal", mean = 0.65, std = 0.01 }\n')
    assert main(["sweep", str(tmp_path / "sweep.toml"), "--out", str(tmp_path / "o")]) == 0


def _refused_before_anything(tmp_path, capsys, args, message):
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(args) == 2
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and captured.err.startswith("ddmr: error: "), captured.err
    assert message in captured.err, captured.err
    assert "Traceback" not in captured.err and "runs simulated" not in captured.out
    assert sorted(p.name for p in tmp_path.iterdir()) == before


@pytest.mark.parametrize("out, message", [
    ("afile.txt", "--out afile.txt: exists and is not a directory"),
    ("afile.txt/sub", "--out afile.txt/sub: {tmp}/afile.txt is a file, not a directory"),
    (".", "--out .: is the current directory or holds it; choose a new directory"),
    ("..", "--out ..: is the current directory or holds it"),
])
def test_unusable_out_is_one_line_before_simulating(tmp_path, capsys, monkeypatch, out, message):
    sweep = _files(tmp_path)
    (tmp_path / "afile.txt").write_text("mine")
    monkeypatch.chdir(tmp_path)
    _refused_before_anything(tmp_path, capsys, ["sweep", str(sweep), "--out", out], message.format(tmp=tmp_path))
    assert (tmp_path / "afile.txt").read_text() == "mine"


def test_read_only_out_is_one_line_before_simulating(tmp_path, capsys, monkeypatch):
    import ddmr.analysis.outputs as outputs
    sweep = _files(tmp_path)
    (tmp_path / "ro").mkdir()
    out = tmp_path / "ro" / "sweep"
    real = os.access
    monkeypatch.setattr(outputs.os, "access",
                        lambda p, mode: False if str(p) == str(tmp_path / "ro") else real(p, mode))
    _refused_before_anything(tmp_path, capsys, ["sweep", str(sweep), "--out", str(out)],
                             f"--out {out}: cannot write in {tmp_path / 'ro'}: permission denied")
    assert list((tmp_path / "ro").iterdir()) == []


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0, reason="root writes in read-only directories")
def test_read_only_out_really_read_only(tmp_path, capsys):
    sweep = _files(tmp_path)
    (tmp_path / "ro").mkdir()
    (tmp_path / "ro").chmod(0o555)
    try:
        _refused_before_anything(tmp_path, capsys, ["sweep", str(sweep), "--out", str(tmp_path / "ro" / "s")],
                                 "cannot write in")
    finally:
        (tmp_path / "ro").chmod(0o755)


@pytest.mark.parametrize("args, message", [
    (["{sweep}", "--out", "{tmp}/a", "--resume", "{tmp}/b"],
     "give SWEEP.toml --out DIR (a new sweep) or --resume DIR (an interrupted one), not both"),
    (["--resume", "{tmp}/b", "--force"], "--force replaces a directory with a new sweep (--out)"),
    (["{sweep}", "--out", "{tmp}/a", "--chunk-size", "0"], "--chunk-size must be >= 1, got 0"),
    (["{sweep}"], "give SWEEP.toml and --out DIR, or --resume DIR"),
    (["--resume", "{tmp}/base.toml"], "--resume {tmp}/base.toml: not a sweep directory (not a directory)"),
])
def test_sweep_option_errors(tmp_path, capsys, args, message):
    sweep = _files(tmp_path)
    args = [a.format(sweep=sweep, tmp=tmp_path) for a in args]
    _refused_before_anything(tmp_path, capsys, ["sweep", *args], message.format(tmp=tmp_path))
