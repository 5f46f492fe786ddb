"""The command line, end to end, as a user runs it (in a subprocess)."""

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ddmr.cli import main
from ddmr.model.params import MotorParams, RobotParams


def ddmr(*args, cwd):
    return subprocess.run([sys.executable, "-m", "ddmr.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_plant_end_to_end_reaches_motor_steady_state(tmp_path):
    # 6 V on both wheels for 1.5 s: the no-load steady state is ω_wheel = u / (K_b N), so
    # v = R u / (K_b N) (independent of the code: SPEC §1.3 with i -> 0, d irrelevant on a line).
    rows = "\n".join(f"{t:.2f},6,6" for t in np.arange(0, 1.51, 0.01))
    inp = _write(tmp_path / "in.csv", "t,u_R,u_L\n" + rows + "\n")
    res = ddmr("plant", "--inputs", inp, "--out", tmp_path / "out.csv", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    with open(tmp_path / "out.csv") as fh:
        table = list(csv.DictReader(fh))
    assert list(table[0]) == ["t", "x", "y", "theta", "v", "omega", "i_R", "i_L"]
    assert len(table) == 151
    assert float(table[0]["v"]) == 0.0
    m, r = MotorParams(), RobotParams()
    v_ss = r.wheel_radius_m * 6.0 / (m.back_emf_constant_v_s_rad * m.gear_ratio)
    # mechanical time constant R_a M_v R²/(k_tau k_emf) ≈ 0.15 s: after 10 of them, 1e-4 is ample
    assert float(table[-1]["v"]) == pytest.approx(v_ss, rel=1e-4)
    assert abs(float(table[-1]["y"])) < 1e-12 and abs(float(table[-1]["omega"])) < 1e-12


def test_plant_torque_actuator_and_payload(tmp_path):
    # Equal torques τ from rest: v̇ = 2τ/(R M_v) (SPEC §1.2, ω stays 0); with the payload
    # from t = 0, M_v grows by 1 kg.
    inp = _write(tmp_path / "in.csv", "t,tau_R,tau_L\n0,0.1,0.1\n1,0.1,0.1\n")
    for payload, extra in ((None, 0.0), ("1.0@0", 1.0)):
        out = tmp_path / "out.csv"
        args = ["plant", "--inputs", inp, "--out", out, "--actuator", "torque", "--force"]
        res = ddmr(*args, *(["--payload", payload] if payload else []), cwd=tmp_path)
        assert res.returncode == 0, res.stderr
        with open(out) as fh:
            last = list(csv.DictReader(fh))[-1]
        assert "i_R" not in last
        assert float(last["v"]) == pytest.approx(0.2 / (0.1 * (0.85 + extra)), rel=1e-12)


@pytest.mark.parametrize("content, args, message", [
    (None, [], "no such file"),
    ("t,a,b\n0,1,1\n", [], "header must be t,u_R,u_L"),
    ("t,u_R,u_L\n0,1,1\n1,abc,1\n", [], "line 3, column u_R: not a number: 'abc'"),
    ("t,u_R,u_L\n0,1,1\n0,1,1\n", [], "line 3: time must increase"),
    ("t,u_R,u_L\n0,1,1\n1,nan,1\n", [], "must be finite"),
    ("t,u_R,u_L\n0,1\n", [], "expected 3 values"),
    ("t,u_R,u_L\n", [], "no data rows"),
    ("t,u_R,u_L\n0,1,1\n", [], "only one data row (line 2); expected at least 2"),
    ("t,u_R,u_L\n0,6,6\n1e16,0,0\n", [], "the inputs span 1e+16 s (t = 0 to 1e+16): 4e+19 integrator steps"),
    ("t,u_R,u_L\n0,6_0,6\n1,0,0\n", [], "line 2, column u_R: not a number: '6_0'"),
    ("t,u_R,u_L\n0,1,1\n1,1,1\n", ["--payload", "1_0@5"], "--payload mass must be a finite number >= 0 kg"),
    ("t,u_R,u_L\n0,1,1\n", ["--actuator", "steam"], "invalid choice: 'steam'"),
    ("t,u_R,u_L\n0,1,1\n", ["--payload", "heavy"], "KG@SECONDS"),
    ("t,u_R,u_L\n0,1,1\n", ["--payload=-1@2"], "payload mass"),
])
def test_plant_bad_input_one_line_exit_2_no_output(tmp_path, content, args, message):
    inp = tmp_path / "in.csv"
    if content is not None:
        inp.write_text(content)
    out = tmp_path / "out.csv"
    res = ddmr("plant", "--inputs", inp, "--out", out, *args, cwd=tmp_path)
    assert res.returncode == 2
    assert res.stderr.count("\n") == 1 and res.stderr.startswith("ddmr: error: ")
    assert message in res.stderr
    assert "Traceback" not in res.stderr
    assert not out.exists()
    assert list(tmp_path.iterdir()) == ([inp] if content is not None else [])


def test_plant_is_bit_reproducible(tmp_path):
    rng = np.random.default_rng(7)
    rows = "\n".join(f"{0.01 * k!r},{float(u1)!r},{float(u2)!r}" for k, (u1, u2) in enumerate(rng.uniform(-12, 12, (200, 2))))
    inp = _write(tmp_path / "in.csv", "t,u_R,u_L\n" + rows + "\n")
    outs = []
    for name in ("a.csv", "b.csv"):
        assert main(["plant", "--inputs", str(inp), "--out", str(tmp_path / name)]) == 0
        outs.append((tmp_path / name).read_bytes())
    assert outs[0] == outs[1]


def test_reproduce_end_to_end(tmp_path):
    out = tmp_path / "rep"
    res = ddmr("reproduce", "--out", out, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "max err>10s" in res.stdout      # the metrics table is printed
    figs = sorted(p.name for p in (out / "figures").glob("fig*.png"))
    assert [f[:5] for f in figs] == [f"fig{n:02d}" for n in range(4, 22)]
    assert "fig06_x_error.png" in figs
    doc = json.loads((out / "metrics.json").read_text())
    runs = doc["runs"]
    assert sorted((r["scenario"], r["controller"]) for r in runs) == [
        ("nominal", "pid"), ("nominal", "smc"), ("payload", "pid"), ("payload", "smc")]
    for r in runs:
        for e in ("e_x", "e_y", "e_theta"):
            for k in ("iae", "ise", "itae", "rms", "max"):
                assert math.isfinite(r[f"{e}_{k}"])
        # RMS² · T ≈ ISE (trapezoid vs mean over 20001 samples): an identity between two metrics
        assert r["e_y_rms"] ** 2 * 20.0 == pytest.approx(r["e_y_ise"], rel=1e-3)
        assert r["e_x_max"] >= r["e_x_rms"]
    with open(out / "metrics.csv") as fh:
        assert len(list(csv.DictReader(fh))) == 4
    md = (out / "reproduction.md").read_text()
    assert md.count("holds") >= 5 and "1000 Hz sampled" in md
    # each run as a results directory, and the report of all of it
    assert sorted(p.name for p in (out / "runs").iterdir()) == [
        "nominal_pid", "nominal_smc", "payload_pid", "payload_smc"]
    assert (out / "runs" / "payload_smc" / "timeseries.parquet").exists()
    assert "does not hold" in (out / "report.html").read_text()
    # the report was made from the runs in memory; `ddmr report` on the files makes the same page
    from ddmr.analysis.report import build_report
    from ddmr.analysis.results import load_results
    assert build_report(load_results([out], names=[out.name])) == (out / "report.html").read_text(encoding="utf-8")
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]   # no temp dirs left


def test_reproduce_refuses_a_file_as_out(tmp_path):
    (tmp_path / "f").write_text("x")
    res = ddmr("reproduce", "--out", tmp_path / "f", cwd=tmp_path)
    assert res.returncode == 2 and "not a directory" in res.stderr and "Traceback" not in res.stderr


def test_no_command_is_a_usage_error(capsys):
    assert main([]) == 2
    assert "ddmr: error:" in capsys.readouterr().err


def test_reproduce_tuned_gains_track_at_1khz(tmp_path):
    # The tuned set exists to track at 1 kHz: every claim-independent check is that both
    # loops capture the path (error < 5 cm for good) in the sampled main setting.
    assert main(["reproduce", "--gains", "tuned", "--out", str(tmp_path / "rep")]) == 0
    doc = json.loads((tmp_path / "rep" / "metrics.json").read_text())
    assert doc["setting"]["mode"] == "sampled" and doc["setting"]["control_period_s"] == 1e-3
    for r in doc["runs"]:
        assert r["capture_time_s"] is not None and r["max_position_error_late_m"] < 0.05
        assert r["supply_saturated_fraction"] < 0.05
