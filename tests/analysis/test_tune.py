"""``ddmr tune`` (issue 13): the tuner finds the optimum of a gain whose objective is scanned
independently (single runs, the same score), unstable candidates are pruned unsimulated, the
study resumes only on the same problem, and bad input is one line with nothing written."""

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from ddmr.analysis import tune
from ddmr.analysis.metrics import run_metrics
from ddmr.analysis.outputs import hold, record_file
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
    assert "exists and is not a ddmr results directory" in capsys.readouterr().err
    assert (d / "mine.txt").read_text() == "keep"


# ---------------------------------------------------------------- under the rules of every writer (issue 21.4)

SMC = ["--loop", "smc", "--trials", "2", "--held-out", "2"]       # a switching law: nothing pruned


def _smc_tune(tmp_path, scenario=PAPER, *extra, out="study"):
    return main(["tune", str(scenario), *[a for s in SHORT for a in ("--set", s)], *SMC,
                 "--robust", str(_sweep(tmp_path, runs=2)), "--out", str(tmp_path / out), *extra])


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("tune")
    assert _smc_tune(root) == 0
    return root


def _copy(study, tmp_path):
    shutil.copytree(study, tmp_path, dirs_exist_ok=True, symlinks=True)
    return tmp_path / "study"


def _one_error(capsys) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("ddmr: error: ") and "Traceback" not in err, err
    return err


def test_a_second_tune_into_the_same_directory_is_refused(study, tmp_path, capsys):
    d = _copy(study, tmp_path)
    before = {p: p.read_bytes() for p in d.rglob("*") if p.is_file()}
    capsys.readouterr()
    assert _smc_tune(tmp_path) == 2
    assert "holds earlier ddmr results (tune); use --force" in _one_error(capsys)
    fd = hold(d)                                             # a tune running in it now
    try:
        for extra in (["--force"], []):
            assert _smc_tune(tmp_path, PAPER, *extra) == 2
            assert "another ddmr command is writing it now" in _one_error(capsys)
        assert main(["tune", "--resume", str(d)]) == 2
        assert "another ddmr command is writing it now" in _one_error(capsys)
    finally:
        os.close(fd)
    assert {p: p.read_bytes() for p in d.rglob("*") if p.is_file()} == before
    assert _smc_tune(tmp_path, PAPER, "--force") == 0
    assert f"replaced {d}" in capsys.readouterr().out


def test_resume_refuses_a_study_whose_waypoints_changed(tmp_path, capsys):
    (tmp_path / "path.csv").write_text("x,y\n0,0\n0.6,0\n0.6,0.4\n")
    scenario = tmp_path / "robot.toml"
    scenario.write_text('[trajectory]\nkind = "waypoints"\nfile = "path.csv"\nspeed_m_s = 0.3\n'
                        'corner_radius_m = 0.1\n[simulation]\nmode = "sampled"\nduration_s = 3.0\n'
                        '[metrics]\nlate_after_s = 1.0\n[[disturbances.payload]]\nmass_kg = 0.5\ntime_s = 1.0\n')
    assert main(["tune", str(scenario), *SMC, "--robust", str(_sweep(tmp_path, runs=2)),
                 "--out", str(tmp_path / "study")]) == 0
    (tmp_path / "path.csv").write_text("x,y\n0,0\n0.6,0\n0.6,0.5\n")     # the scenario file itself unchanged
    capsys.readouterr()
    assert main(["tune", "--resume", str(tmp_path / "study"), "--trials", "3"]) == 2
    assert "resolves to changed since the study began" in _one_error(capsys)


def test_a_robustness_key_the_scenario_lacks_is_one_line(tmp_path, capsys):
    (tmp_path / "robot.toml").write_text("[simulation]\nduration_s = 1.0\n")        # no payload to draw
    assert main(["tune", str(tmp_path / "robot.toml"), *SMC, "--robust", str(_sweep(tmp_path)),
                 "--out", str(tmp_path / "study")]) == 2
    assert "disturbances.payload has no entry [0]" in _one_error(capsys)
    assert not (tmp_path / "study").exists()


@pytest.mark.parametrize("held_out", ["-1", "0"])
def test_held_out_must_be_a_number_of_runs(tmp_path, capsys, held_out):
    assert _tune(tmp_path, "--held-out", held_out) == 2
    assert f"--held-out: must be a whole number of runs from 1 to 10,000,000, got {held_out}" in _one_error(capsys)
    assert not (tmp_path / "study").exists()


@pytest.mark.parametrize("damage, message", [
    (b"not json", "not JSON (JSONDecodeError)"),
    (b"{}", "tune.json: scenario: expected str, got None"),
    (b"\xff\xfe{", "not JSON (UnicodeDecodeError)"),
    ("low_above_high", "tune.json: knobs[0]: expected low < high"),
])
def test_a_damaged_tune_json_is_one_line(study, tmp_path, capsys, damage, message):
    d = _copy(study, tmp_path)
    if damage == "low_above_high":
        doc = json.loads((d / tune.SETTINGS).read_text())
        doc["knobs"][0]["low"], doc["knobs"][0]["high"] = doc["knobs"][0]["high"], doc["knobs"][0]["low"]
        damage = json.dumps(doc).encode()
    (d / tune.SETTINGS).write_bytes(damage)
    before = (d / tune.STUDY).read_bytes()
    capsys.readouterr()
    assert main(["tune", "--resume", str(d)]) == 2
    assert "tune.json is not the file ddmr wrote (edited or damaged)" in _one_error(capsys)
    record_file(d, tune.SETTINGS)               # as if ddmr had written it so: its content is checked too
    assert main(["tune", "--resume", str(d)]) == 2
    assert message in _one_error(capsys)
    assert (d / tune.STUDY).read_bytes() == before


@pytest.mark.parametrize("content", [b"", b"not a database at all", b"SQLite format 3\x00" + b"\x00" * 200])
def test_a_study_db_that_is_not_a_study_is_one_line(study, tmp_path, capsys, content):
    d = _copy(study, tmp_path)
    (d / tune.STUDY).write_bytes(content)
    capsys.readouterr()
    assert main(["tune", "--resume", str(d), "--trials", "3"]) == 2
    err = _one_error(capsys)
    assert ("not an SQLite database" in err) or ("cannot open the study" in err), err


def test_a_new_tune_that_fails_after_its_checks_leaves_nothing(tmp_path, capsys, monkeypatch):
    def fail(*args, **kwargs):
        raise tune.TuneError("no trial completed: every candidate was pruned as unstable; widen the ranges (--range)")
    monkeypatch.setattr(tune, "run_study", fail)
    assert _smc_tune(tmp_path) == 2
    assert "no trial completed" in _one_error(capsys)
    assert not (tmp_path / "study").exists() and not list(tmp_path.glob(".study*"))
    monkeypatch.undo()
    assert _smc_tune(tmp_path) == 0                      # so the same command then works


def test_ctrl_c_keeps_the_study_resumable_and_prints_no_traceback(tmp_path, capsys, monkeypatch):
    calls = []

    def interrupted(self, gains):
        calls.append(gains)
        raise KeyboardInterrupt
    monkeypatch.setattr(tune.Robust, "evaluate", interrupted)
    assert _smc_tune(tmp_path) == 130
    err = capsys.readouterr().err
    assert calls and "Traceback" not in err and "Trial" not in err
    assert err.splitlines() == [f"ddmr: the study so far is kept: continue it with ddmr tune --resume {tmp_path / 'study'}",
                                "ddmr: interrupted"]
    monkeypatch.undo()
    assert main(["tune", "--resume", str(tmp_path / "study")]) == 0
