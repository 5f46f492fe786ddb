"""``ddmr tune`` (issue 13): the tuner finds the optimum of a gain whose objective is scanned
independently (single runs, the same score), unstable candidates are pruned unsimulated, the
study resumes only on the same problem, and bad input is one line with nothing written."""

import json
from pathlib import Path

import numpy as np
import pytest

from ddmr.analysis import tune
from ddmr.analysis.metrics import run_metrics
from ddmr.cli import main
from ddmr.scenario import build, load_scenario

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "src" / "ddmr" / "scenarios" / "paper_payload_pid.toml"
SHORT = ['simulation.mode="sampled"', "simulation.duration_s=3", "metrics.late_after_s=1",
         "disturbances.payload[0].time_s=1.5"]


def _sweep(tmp_path, runs=8):
    path = tmp_path / "robust.toml"
    path.write_text(f'scenario = "ignored.toml"\nruns = {runs}\nseed = 5\n[parameters]\n'
                    '"disturbances.payload[0].mass_kg" = { dist = "uniform", low = 0.0, high = 2.0 }\n')
    return path


def test_it_finds_the_optimum_of_a_scanned_gain(tmp_path):
    # computed torque's rate_v on the paper's robot: too low and the robot lags, too high and
    # the 12 V supply saturates (a 1 m penalty per unit of saturated fraction): an interior
    # optimum, near 29 1/s. The objective is scanned here from single runs (the single-run
    # engine and ddmr run's metrics), then tuned with the batch engine: the tuner's objective
    # is within 0.5 % of the scan's best (the scan's 5 % steps move it by < 0.1 %: the
    # minimum is flat, ±10 % in the gain is ±0.1 % in the objective) and its gain within 25 %
    sweep = _sweep(tmp_path)
    settings = tune.new_settings(PAPER, SHORT, "computed_torque", sweep, objectives=["error"], sampler="tpe",
                                 seed=1, ranges={"rate_v": (2.0, 2000.0)}, params=["rate_v"],
                                 penalty_saturation_m=1.0, penalty_chatter_m=0.0, held_out_runs=4)
    robust = tune.Robust(PAPER, SHORT, sweep, "computed_torque")
    grid = np.geomspace(5.0, 200.0, 76)                 # 5 % apart

    def scanned(rate):
        per_run = []
        for scenario, spec in robust.with_gains({"rate_v": rate}):
            r = spec.simulate()
            per_run.append(run_metrics(r, spec.metrics) | {"ok": r.ok})
        m = {k: np.array([p.get(k, np.nan) for p in per_run], dtype=float) for k in per_run[0]}
        m["ok"] = m["ok"].astype(bool)
        return tune.score(m, u_max=12.0, period_s=1e-3, w_sat=1.0, w_chat=0.0)["objective"]
    values = np.array([scanned(r) for r in grid])
    best = int(np.argmin(values))
    assert 0 < best < len(grid) - 1                     # interior
    out = tmp_path / "study"
    out.mkdir()
    doc = tune.run_study(settings, out, trials=40)
    assert abs(np.log(doc["best"]["rate_v"] / grid[best])) < np.log(1.25)
    assert doc["best_values"][0] <= values[best] * 1.005
    # and the batch engine's score of the scan's best equals the single runs' (the same runs)
    parts = tune.score(robust.evaluate({"rate_v": grid[best]}), u_max=12.0, period_s=1e-3, w_sat=1.0, w_chat=0.0)
    assert parts["objective"] == pytest.approx(values[best], rel=1e-12)


def _tune(tmp_path, *extra, trials=6, out="study"):
    return main(["tune", str(PAPER), *[a for s in SHORT for a in ("--set", s)], "--loop", "pid",
                 "--robust", str(_sweep(tmp_path)), "--trials", str(trials), "--out", str(tmp_path / out), *extra])


def test_the_command_writes_a_study_that_resumes_on_the_same_problem_only(tmp_path, capsys):
    assert _tune(tmp_path) == 0
    d = tmp_path / "study"
    doc = json.loads((d / "tuning.json").read_text())
    assert doc["trials_complete"] + doc["trials_pruned"] == 6
    # the paper's gains, the first trial, are unstable at 1 kHz: pruned before any simulation
    first = doc["trials"][0]
    assert first["state"] == "pruned" and first["spectral_radius"] > 1.0 and "p95_error_m" not in first
    tuned = load_scenario(d / "tuned.toml")
    assert tuned.controller.pid.kp == pytest.approx(doc["best"]["kp"])
    assert build(tuned) is not None
    assert (d / "report.html").read_text().count("class='plot-spec'") >= 3
    assert main(["tune", "--resume", str(d), "--trials", "9"]) == 0
    again = json.loads((d / "tuning.json").read_text())
    assert again["trials_complete"] + again["trials_pruned"] == 9
    assert [t["params"] for t in again["trials"][:6]] == [t["params"] for t in doc["trials"]]
    capsys.readouterr()
    (tmp_path / "robust.toml").write_text((tmp_path / "robust.toml").read_text().replace("runs = 8", "runs = 9"))
    assert main(["tune", "--resume", str(d), "--trials", "12"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "changed since the study began" in err[0]


@pytest.mark.parametrize("extra, message", [
    (["--range", "kp=5"], "--range 'kp=5': expected KEY=LO:HI"),
    (["--range", "gamma=1:2"], "'gamma' is not a numeric gain of controller.pid"),
    (["--objectives", "energy"], "--objectives energy: expected error or error,energy"),
    (["--trials", "0"], "--trials: must be >= 1, got 0"),
])
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys, extra, message):
    assert _tune(tmp_path, *extra) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not (tmp_path / "study").exists()


def test_a_directory_with_files_is_refused_and_kept(tmp_path, capsys):
    d = tmp_path / "study"
    d.mkdir()
    (d / "mine.txt").write_text("keep")
    assert _tune(tmp_path) == 2
    assert "exists and is not an empty directory" in capsys.readouterr().err
    assert (d / "mine.txt").read_text() == "keep"
