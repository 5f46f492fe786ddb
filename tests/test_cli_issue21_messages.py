"""Messages that misled, and tracebacks, of issue 21 item 10: each now one line naming its
cause, exit status 2 for a user error (1 for a run that diverged), no traceback."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from ddmr.cli import main

TEMPLATE = Path(__file__).resolve().parents[1] / "src" / "ddmr" / "scenarios" / "paper_nominal_pid.toml"
ERR = f"ddmr: error: {TEMPLATE}: "


def _one_line(capsys, args, status=2):
    rc = main([str(a) for a in args])
    err = capsys.readouterr().err
    assert rc == status and err.count("\n") == 1 and "Traceback" not in err, (rc, err)
    return err


# ---------------------------------------------------------------- ddmr analyze --speed

@pytest.mark.parametrize("speed, why", [
    ("1e5", "beyond |v| = 50 m/s, where a run counts as diverged"),         # was a LinAlgError traceback
    ("1000", "beyond |v| = 50 m/s, where a run counts as diverged"),
    ("10", "its inputs saturate at the ±12 V supply"),                       # was "spectral radius nan"
])
def test_analyze_at_a_speed_the_robot_cannot_hold_names_the_speed(capsys, speed, why):
    err = _one_line(capsys, ["analyze", TEMPLATE, f"--speed={speed}", "--no-period-search"])
    v = f"{float(speed):g}"
    assert err == (f"{ERR}--speed {v}: no equilibrium of the loop at v = {v} m/s, more than the robot can hold "
                   f"({why}); give a lower --speed\n")


@pytest.mark.parametrize("speed, shown", [("0", "0.0"), ("-1", "-1.0"), ("nan", "nan"), ("inf", "inf")])
def test_analyze_refuses_a_speed_that_is_no_speed(capsys, speed, shown):
    err = _one_line(capsys, ["analyze", TEMPLATE, f"--speed={speed}", "--no-period-search"])
    assert err == f"{ERR}--speed: must be a finite speed > 0 [m/s], got {shown}\n"


@pytest.mark.parametrize("overrides, where", [
    (["--speed=3"], "at v = 3 m/s the ±12 V supply saturates the wheel inputs (10.44, 10.44 at the equilibrium) "
                    "when y moves by 0.0001 from it"),
    (["--set", 'controller.tracking="pure_pursuit"'],
     "at v = 1.41421 m/s the ±12 V supply saturates the wheel inputs (4.921, 4.921 at the equilibrium) when y "
     "moves by 0.0001 from it"),
])
def test_analyze_names_saturation_where_it_is_the_cause(capsys, overrides, where):
    err = _one_line(capsys, ["analyze", TEMPLATE, *overrides, "--no-period-search"])
    assert err == (f"{ERR}controller.pid: {where}: the limiter is active at the linearisation point, so the loop "
                   "has no linearisation there (saturation, not the law itself); analyse a lower --speed, or "
                   "lower the gains that drive the input to its limit\n")
    assert "switching" not in err


def test_analyze_still_calls_a_switching_law_one(capsys):
    err = _one_line(capsys, ["analyze", TEMPLATE, "--set", 'controller.velocity_loop="smc"', "--no-period-search"])
    assert err == (f"{ERR}controller.smc: the loop is not differentiable at its equilibrium, so it has no "
                   "linearisation to analyse (a switching law): give it a boundary layer "
                   "(controller.smc.boundary_layer_v, boundary_layer_w)\n")


def test_analyze_of_an_absurd_robot_is_one_line(capsys):
    # a 1 nm wheel: round-off makes a bookkeeping state seem to act (was a KeyError traceback)
    err = _one_line(capsys, ["analyze", TEMPLATE, "--set", "robot.wheel_radius_m=1e-9", "--no-period-search"])
    assert err.startswith(f"{ERR}the linearisation is numerically degenerate at v = 1.41421 m/s: "), err


# ---------------------------------------------------------------- stdout closed

@pytest.mark.parametrize("closed", [">&-", ">&- 2>&-"])
def test_a_closed_stdout_is_no_traceback(tmp_path, closed):
    bad = tmp_path / "bad.toml"
    bad.write_text("[simulation]\nduration_s = -1\n")
    for file, status in ((TEMPLATE, 0), (bad, 2)):
        res = subprocess.run(["bash", "-c", f'"$0" -m ddmr validate "$1" {closed}', sys.executable, str(file)],
                             capture_output=True, text=True, timeout=120)
        assert res.returncode == status, res.stderr
        assert "Traceback" not in res.stderr and res.stdout == ""
        if status and "2>&-" not in closed:
            assert res.stderr.startswith(f"ddmr: error: {bad}: simulation.duration_s: ") and \
                res.stderr.count("\n") == 1, res.stderr


def test_a_run_with_stdout_closed_writes_its_results(tmp_path):
    out = tmp_path / "r"
    res = subprocess.run(["bash", "-c", '"$0" -m ddmr run "$1" --out "$2" --set simulation.duration_s=0.5 '
                          '--set output.figures=false >&-', sys.executable, str(TEMPLATE), str(out)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0 and "Traceback" not in res.stderr, res.stderr
    assert json.loads((out / "metadata.json").read_text())["status"] == "ok"


# ---------------------------------------------------------------- --set labels

@pytest.mark.parametrize("override, problem", [
    ('controller.pid.kp="abc"', "controller.pid.kp: Input should be a valid number (got 'abc')"),   # a wrong type
    ("controller.pid.kp=-5", "controller.pid.kp: Input should be greater than or equal to 0 (got -5)"),
    ("simulation.substeps=1", "simulation.substeps: 1 gives a 1 ms RK4 step"),      # an invalid value
    # cross-field problems, reported at another key than the one set
    ("simulation.duration_s=0.0005",
     "simulation.control_period_s: must be <= simulation.duration_s (0.0005), got 0.001"),
    ("motors.armature_inductance_h=1e-9", 'simulation.substeps: "auto" needs 7,092,423 RK4 steps'),
    ('actuator.kind="velocity"', "controller.velocity_loop: 'none' (ideal velocity tracking) needs"),
    ('trajectory.kind="line"', "trajectory.amplitude_m: unknown key"),  # the file's keys of another kind
])
def test_a_problem_an_override_causes_is_labelled_with_it(tmp_path, capsys, override, problem):
    rc = main(["run", str(TEMPLATE), "--out", str(tmp_path / "r"), "--set", override])
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert rc == 2 and lines and "Traceback" not in err, err
    assert all(line.startswith(f"ddmr: error: --set {override}: ") for line in lines), err
    assert lines[0].startswith(f"ddmr: error: --set {override}: {problem}"), err
    assert str(TEMPLATE) not in err and list(tmp_path.iterdir()) == []


def test_of_several_overrides_the_one_that_caused_it_is_named(tmp_path, capsys):
    rc = main(["run", str(TEMPLATE), "--out", str(tmp_path / "r"), "--set", "controller.pid.kp=50",
               "--set", "simulation.duration_s=0.0005", "--set", "output.csv=true"])
    err = capsys.readouterr().err
    assert rc == 2 and err == ("ddmr: error: --set simulation.duration_s=0.0005: simulation.control_period_s: "
                               "must be <= simulation.duration_s (0.0005), got 0.001\n"), err


# ---------------------------------------------------------------- ddmr report of a compare directory

def test_report_of_a_compare_directory_says_what_it_is(tmp_path, capsys):
    cmp = tmp_path / "cmp"
    assert main(["compare", str(TEMPLATE), "--controllers", "kbbc+pid", "--out", str(cmp),
                 "--set", "simulation.duration_s=0.5", "--set", "metrics.late_after_s=0.2"]) == 0
    capsys.readouterr()
    err = _one_line(capsys, ["report", cmp, "--out", tmp_path / "r.html"])
    assert err == (f"ddmr: error: {cmp}: a `ddmr compare` directory, not a run directory: its own report is "
                   f"{cmp / 'report.html'} (open it in a browser)\n")
    assert not (tmp_path / "r.html").exists()


def test_report_of_a_folder_of_runs_names_them(tmp_path, capsys):
    runs = tmp_path / "ddmr-runs"
    for name in ("a", "b"):
        (runs / name).mkdir(parents=True)
        (runs / name / "scenario.toml").write_text("")
        (runs / name / "metadata.json").write_text("{}")
    err = _one_line(capsys, ["report", runs, "--out", tmp_path / "r.html"])
    assert err == (f"ddmr: error: {runs}: not a run directory (no scenario.toml); give a directory written by "
                   f"`ddmr run` or `ddmr reproduce`; or report the run directories inside it: ddmr report "
                   f"{runs / 'a'} {runs / 'b'}\n")


# ---------------------------------------------------------------- the reason of a divergence

_LOOP = '''
import dataclasses
import math

import numba

from ddmr.control import VelocityLoop, param, register

jit_inline = numba.njit(inline="always", error_model="numpy")


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class Broken(VelocityLoop):
    """PI on v and omega whose {what} turns NaN."""

    kp: float = param(20.0, unit="1/s", symbol="k_p", gt=0.0, description="proportional gain")
    ki: float = param(50.0, unit="1/s^2", symbol="k_i", ge=0.0, description="integral gain")
    name = "broken"
    title = "B"
    summary = "PI that breaks"
    state = ("z_v", "z_w")


@jit_inline
def _law(k, s, e_v, e_w, vc_dot, wc_dot, xc, pn, u_max):
    a_v = vc_dot + k.kp * e_v + k.ki * xc[0]
    a_w = wc_dot + k.kp * e_w + k.ki * xc[1]
    u1 = pn.R * pn.M_v * a_v
    u2 = pn.R * pn.M_w * a_w / pn.L
    bad = s[0] > 0.05
    {body}


@jit_inline
def _init(k, e_v, e_w):
    return 0.0, 0.0


Broken.law = _law
Broken.init = _init
register(Broken)
'''

_SCENARIO = '''name = "broken"
[actuator]
kind = "torque"
[trajectory]
kind = "circle"
[controller]
velocity_loop = "broken.py:Broken"
[simulation]
duration_s = 0.5
control_period_s = 0.001
mode = "sampled"
[output]
figures = false
'''


def _diverge(tmp_path, capsys, what, body):
    (tmp_path / "broken.py").write_text(_LOOP.replace("{what}", what).replace("{body}", body))
    (tmp_path / "s.toml").write_text(_SCENARIO)
    out = tmp_path / "r"
    rc = main(["run", str(tmp_path / "s.toml"), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 1 and "Traceback" not in err, err
    reason = json.loads((out / "metadata.json").read_text())["reason"]
    assert f"ddmr: error: {tmp_path / 's.toml'}: {reason}\n" in err
    return reason


def test_a_loop_state_that_turns_nan_is_named_in_the_reason(tmp_path, capsys):
    reason = _diverge(tmp_path, capsys, "state z_v",
                      "return 0.5 * (u1 + u2), 0.5 * (u1 - u2), (math.nan if bad else e_v, e_w), math.nan, math.nan")
    head, state = reason.split("; the plant's state: ")
    assert head.startswith("diverged at t = ") and head.endswith(": the controller's state broken.z_v = nan is not "
                                                                  "finite"), reason
    t = float(head.split("diverged at t = ")[1].split(" s")[0])
    assert 0 < t < 0.5
    assert all(v.split("=")[1] not in ("nan", "inf", "-inf") for v in state.split(", ")), "the plant was finite"


def test_a_command_that_turns_nan_is_named_in_the_reason(tmp_path, capsys):
    reason = _diverge(tmp_path, capsys, "command",
                      "return (math.nan if bad else 0.5 * (u1 + u2)), 0.5 * (u1 - u2), (e_v, e_w), math.nan, math.nan")
    assert reason.startswith("diverged at t = ") and ": the command u_R = nan of the sample at t = " in reason, reason
    assert " s is not finite; the plant's state: " in reason
