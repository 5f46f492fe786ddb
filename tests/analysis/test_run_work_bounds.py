"""`ddmr run` bounds the work of a run, not only its samples and memory (issue 21, item 7):
integrator steps (samples × substeps), NMPC solve steps (solves × horizon steps) and MuJoCo
steps (duration / timestep), each refused above about an hour with the estimate in one
line, before anything is written; `ddmr compare` bounds each of its single runs the same
way; and on a terminal the progress shows from the start."""

import os
import re
import select
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ddmr.analysis import run as run_module
from ddmr.analysis.run import MAX_INTEGRATOR_STEPS, MAX_PHYSICS_STEPS, MAX_SOLVE_STEPS, estimate_run
from ddmr.cli import build_parser, main
from ddmr.scenario import load_scenario

TEMPLATE = Path(__file__).resolve().parents[2] / "src" / "ddmr" / "scenarios" / "paper_nominal_pid.toml"
SAMPLED = ['simulation.mode="sampled"']
NMPC = SAMPLED + ['controller.tracking="nmpc"']
MUJOCO = SAMPLED + ['plant.model="mujoco"']


def _sets(overrides):
    return [a for o in overrides for a in ("--set", o)]


def _refused(tmp_path, capsys, overrides, command="run"):
    out = tmp_path / "res"
    args = [command, str(TEMPLATE), "--out", str(out), *_sets(overrides)]
    if command == "compare":
        args[2:2] = ["--controllers", "nmpc+pid"]
    rc = main(args)
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert list(tmp_path.iterdir()) == [], "nothing written"
    return err


def test_the_estimate_counts_each_kind_of_work():
    # 20 s at 1 kHz: 20,000 periods of 4 RK4 steps ("auto"), in both modes
    for mode in ("sampled", "continuous"):
        est = estimate_run(load_scenario(TEMPLATE, [f'simulation.mode="{mode}"']))
        assert (est.integrator_steps, est.solve_steps, est.physics_steps) == (80_000, 0, 0)
        assert est.work_s == pytest.approx(80_000 * run_module.STEP_COST_S[mode])
    # NMPC at 20 Hz, 20 horizon steps: a solve at 0 and every 50 samples, 401 in all
    est = estimate_run(load_scenario(TEMPLATE, NMPC))
    assert est.solve_steps == 401 * 20 and est.integrator_steps == 80_000
    # MuJoCo at its 0.1 ms step: 200,000 steps and the 500 of the contacts settling; no RK4 steps
    pytest.importorskip("mujoco")
    est = estimate_run(load_scenario(TEMPLATE, MUJOCO))
    assert (est.integrator_steps, est.physics_steps) == (0, 200_500)


def test_the_shipped_runs_are_far_inside_the_bounds():
    est = estimate_run(load_scenario(TEMPLATE))
    assert est.work_s < 1.0 and est.integrator_steps < MAX_INTEGRATOR_STEPS["continuous"] / 1000


def test_substeps_beyond_an_hour_of_integrator_steps_are_one_line(tmp_path, capsys):
    # the case: substeps = 10000 (allowed) for 5,000 s, sampled: about 5.5 h
    err = _refused(tmp_path, capsys, SAMPLED + ["simulation.substeps=10000", "simulation.duration_s=5000"])
    assert err == (f"ddmr: error: {TEMPLATE}: simulation.substeps: 5000 s at 0.001 s per sample and 10000 "
                   "substeps is 50,000,000,000 integrator steps, about 5.8 h of work (0.42 us a step sampled), "
                   "more than the limit of 8,000,000,000 (about an hour); lower simulation.substeps, shorten "
                   "simulation.duration_s or lengthen simulation.control_period_s\n")


def test_nmpc_beyond_an_hour_of_solve_steps_is_one_line(tmp_path, capsys):
    # the case: rate_hz = 1000 and horizon_steps = 200 (both allowed), 20 s: about 70 min
    err = _refused(tmp_path, capsys, NMPC + ["controller.nmpc.rate_hz=1000", "controller.nmpc.horizon_steps=200"])
    assert err == (f"ddmr: error: {TEMPLATE}: controller.nmpc.horizon_steps: 20,001 solves (1000 Hz for 20 s) "
                   "of 200 horizon steps is 4,000,200 solve steps, about 67 min of work (about 1 ms a horizon "
                   f"step), more than the limit of {MAX_SOLVE_STEPS:,} (about an hour); lower "
                   "controller.nmpc.rate_hz or controller.nmpc.horizon_steps, or shorten simulation.duration_s\n")


def test_a_tiny_mujoco_step_is_one_line(tmp_path, capsys):
    pytest.importorskip("mujoco")
    # the case: timestep_s = 1e-9 took 72 s for the first 9 ms
    err = _refused(tmp_path, capsys, MUJOCO + ["plant.timestep_s=1e-9"])
    assert err == (f"ddmr: error: {TEMPLATE}: plant.timestep_s: 20 s in MuJoCo steps of 1e-09 s is "
                   "20,000,000,500 physics steps, about 3.5 days of work (about 15 us a step), more than the "
                   f"limit of {MAX_PHYSICS_STEPS:,} (about an hour); raise plant.timestep_s or shorten "
                   "simulation.duration_s\n")


def test_compare_bounds_each_single_run(tmp_path, capsys):
    err = _refused(tmp_path, capsys, NMPC + ["controller.nmpc.rate_hz=1000", "controller.nmpc.horizon_steps=200"],
                   command="compare")
    assert err.startswith(f"ddmr: error: {TEMPLATE}: nmpc+pid: controller.nmpc.horizon_steps: 20,001 solves "
                          "(1000 Hz for 20 s) of 200 horizon steps is 4,000,200 solve steps"), err


def test_the_help_of_run_lists_the_limits():
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    text = " ".join(sub.choices["run"].format_help().split())
    assert "10 M samples" in text and "8e9 integrator steps sampled" in text and "1.5e9 continuous" in text
    assert "3e6 NMPC solve steps" in text and "2e8 MuJoCo steps" in text
    assert (MAX_INTEGRATOR_STEPS, MAX_SOLVE_STEPS, MAX_PHYSICS_STEPS) == (
        {"sampled": 8e9, "continuous": 1.5e9}, 3e6, 2e8)
    readme = " ".join((TEMPLATE.parents[3] / "README.md").read_text().split())
    for limit in ("8×10⁹ integrator steps sampled, 1.5×10⁹ continuous", "3×10⁶ NMPC solve steps",
                  "2×10⁸ MuJoCo steps"):
        assert limit in readme, limit


@pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pseudo-terminal")
def test_on_a_terminal_the_run_shows_its_stage_before_it_simulates(tmp_path):
    # stderr a terminal: the bar's first stage is drawn at 0 of the samples, before the
    # first sample (where a first run compiles the kernels for about 40 s)
    master, slave = os.openpty()
    env = dict(os.environ, TERM="xterm", COLUMNS="120")
    env.pop("NO_COLOR", None)
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "ddmr", "run", str(TEMPLATE), "--out", str(tmp_path / "r"),
                             *_sets(["simulation.duration_s=2", "output.figures=false"])],
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=slave, env=env)
    os.close(slave)
    seen, first = b"", None
    while True:
        ready, _, _ = select.select([master], [], [], 120)
        if not ready:
            break
        try:
            chunk = os.read(master, 65536)
        except OSError:
            break
        if not chunk:
            break
        seen += chunk
        if first is None and b"simulating (samples)" in seen:
            first = time.perf_counter() - start
    proc.communicate(timeout=300)
    os.close(master)
    assert proc.returncode == 0, seen
    plain = re.sub(rb"\x1b\[[0-9;?]*[A-Za-z]", b"", seen)
    assert first is not None and b"simulating (samples)" in plain and b" 0/2001 " in plain, plain
