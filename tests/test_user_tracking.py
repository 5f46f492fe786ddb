"""A user's own tracking law, ``controller.tracking = "FILE.py:CLASS"`` (issue 23, item 3):
examples/extending/kanayama.py run by ``ddmr run``, ``ddmr sweep`` and ``ddmr compare``, in
both engines. Checked against the kinematic closed loop written again here and solved by
scipy, the batch engine against the single run bit for bit, and its results read back
without importing it."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ddmr.cli import main
from ddmr.scenario import build, load_scenario
from ddmr.sim.batch import simulate_batch

LAW = Path(__file__).resolve().parents[1] / "examples" / "extending" / "kanayama.py"
SPEC = f"{LAW}:Kanayama"


def _scenario(tmp_path, extra=""):
    path = tmp_path / "s.toml"
    path.write_text(f'[controller]\ntracking = "{SPEC}"\n[controller.kanayama]\nk_theta = 6.0\n'
                    '[controller.pid]\nkp = 20.0\nki = 65.0\nkd = 0.05\n'        # the tuned gains: a 1 kHz sampled loop
                    f'[simulation]\nduration_s = 3.0\n[metrics]\nlate_after_s = 1.0\n[output]\nfigures = false\n{extra}')
    return path


def test_the_ideal_closed_loop_is_the_kinematic_one_solved_by_scipy(tmp_path, unicycle_ivp):
    # unicycle + Kanayama's law (heading term unscaled), written again here, solved to 1e-12
    path = _scenario(tmp_path, '[actuator]\nkind = "velocity"\n')
    text = path.read_text().replace("[controller]\n", '[controller]\nvelocity_loop = "none"\n')
    path.write_text(text.replace("[simulation]\n", '[simulation]\nmode = "continuous"\nsubsteps = 8\n'
                                                   "initial_pose = [0.0, -0.1, 0.2]\n"))
    spec = build(load_scenario(path))
    r = spec.simulate()
    assert r.ok
    traj, (kx, ky, kth) = spec.trajectory, (1.5, 100.0, 6.0)

    ref = unicycle_ivp(traj, lambda ex, ey, eth, vr, wr: (vr * math.cos(eth) + kx * ex,
                                                          wr + ky * vr * ey + kth * math.sin(eth)),
                       (0.0, -0.1, 0.2), r.t_s)
    for j, key in enumerate(("x", "y", "theta")):
        assert np.abs(r.signals[key] - ref[j]).max() < 1e-8, key
    # its Lyapunov function is logged, and it falls (V̇ = −k_x e_x² − (k_θ/k_y) sin² e_θ)
    lyap = r.signals["lyapunov"]
    assert lyap[0] > 0 and np.all(np.diff(lyap) <= 1e-12)


def test_the_batch_engine_gives_the_single_runs_metrics(tmp_path):
    from ddmr.analysis.metrics import run_metrics
    specs = [build(load_scenario(_scenario(tmp_path), overrides=[f"robot.chassis_mass_kg={m}"]))
             for m in (0.5, 0.6, 0.65, 0.7, 0.8)]
    lanes = simulate_batch(specs)                   # five runs: the SIMD lanes
    one = simulate_batch(specs[:2])                 # two: run by run
    for i, spec in enumerate(specs):
        single = run_metrics(spec.simulate())
        for key in ("e_x_rms", "e_y_max", "e_theta_iae", "tau_R_peak_nm", "electrical_energy_j"):
            assert lanes[key][i] == single[key], (i, key)
            if i < 2:
                assert one[key][i] == single[key], (i, key)


def test_run_sweep_and_compare_run_it_and_readers_never_import_it(tmp_path, capsys):
    path = _scenario(tmp_path)
    assert main(["run", str(path), "--out", str(tmp_path / "run")]) == 0
    assert "ddmr: warning" not in capsys.readouterr().err       # it tracks: no warning of any kind
    meta = json.loads((tmp_path / "run" / "metadata.json").read_text())
    assert meta["tracking_plugin"]["name"] == "kanayama" and meta["tracking_plugin"]["spec"] == SPEC
    assert meta["tracking_plugin"]["parameters"]["k_theta"]["unit"] == "1/s"
    # read back in a fresh process: the report is made without importing the law
    done = subprocess.run([sys.executable, "-m", "ddmr.cli", "report", str(tmp_path / "run"), "--out",
                           str(tmp_path / "report.html")], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "loading user code" not in done.stderr and "Kanayama" in (tmp_path / "report.html").read_text()
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(f'scenario = "{path}"\nruns = 4\nseed = 1\ncontrollers = ["pid"]\n[parameters]\n'
                     '"robot.chassis_mass_kg" = { dist = "uniform", low = 0.6, high = 0.7 }\n')
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "sweep")]) == 0
    summary = json.loads((tmp_path / "sweep" / "summary.json").read_text())
    assert summary["pid"]["runs"] == 4 and summary["pid"]["diverged_fraction"] == 0.0
    out = tmp_path / "cmp"
    assert main(["compare", str(path), "--controllers", f"{SPEC}+pid,kbbc+pid", "--out", str(out)]) == 0
    ranking = json.loads((out / "ranking.json").read_text())
    assert ranking["skipped"] == [] and [r["status"] for r in ranking["records"]] == ["ok", "ok"]
    assert {r["controller"] for r in ranking["records"]} == {f"{SPEC}+pid", "kbbc+pid"}


def test_a_law_that_is_not_compiled_is_one_line(tmp_path, capsys):
    bad = tmp_path / "plain.py"
    bad.write_text(LAW.read_text().replace('@numba.njit(inline="always", error_model="numpy")\n', "")
                   .replace('name = "kanayama"', 'name = "plain_kanayama"'))
    path = tmp_path / "s.toml"
    path.write_text('[controller]\ntracking = "plain.py:Kanayama"\n[simulation]\nduration_s = 1.0\n')
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0] == f"ddmr: loading user code {bad}"           # the scenario is code: ddmr says so
    assert len(err) == 2 and "plain.py:Kanayama: law is a plain Python function" in err[1], err
