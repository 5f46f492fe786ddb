"""A user's velocity loop (a plug-in, FILE.py:CLASS) is code: the commands that simulate it
and `ddmr validate` import it, say so, and check its law before anything is made, one line
and exit status 2 for each way it can misbehave (tests/plugins/ holds the corpus); reading
results (report, animate) never imports it, and works from what the run stored of it, after
its file is gone too (issue 21, items 2 and 3).

The misbehaving loops fail before any kernel of a run is compiled (the check compiles the
law alone and the engine's one-sample functions, cached per version of the file); the runs
here that simulate (a loop that returns NaN, a loop copied to a new place) pay the
compilation of the single-run kernels for a user's loop, once per session for the copy.
"""

import hashlib
import json
import shutil
import sys
from pathlib import Path

import pytest

from ddmr.cli import main

PLUGINS = Path(__file__).resolve().parent / "plugins"
SCENARIO = PLUGINS / "scenario.toml"
NOTICE = "ddmr: loading user code "
LAW = "(u_R, u_L, rates, sigma_1, sigma_2)"
ONE_LINE_EXIT = "a loop's file must only define and register its loop"

pytestmark = pytest.mark.usefixtures("forget_user_loops")


def _forget_imports():
    """As a new process: no user's file imported (each command then imports it afresh)."""
    from ddmr.control import user
    for name in [m for m in sys.modules if m.startswith("ddmr_user_")]:
        del sys.modules[name]
    user._LOADED.clear()


def _cli(capsys, *argv):
    """``ddmr ARGV`` in this process, as a new process would run it: (status, stdout, stderr)."""
    _forget_imports()
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


def _files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


# (FILE.py:CLASS, what is wrong: the message after "controller.velocity_loop: "; {spec} is
# the spec as the scenario gives it, {path} the file it names)
CORPUS = [
    ("exit_zero.py:ExitZero", f"'{{spec}}': importing {{path}} called sys.exit(0); {ONE_LINE_EXIT}"),
    ("exit_three.py:ExitThree", f"'{{spec}}': importing {{path}} called sys.exit(3); {ONE_LINE_EXIT}"),
    ("raises_at_import.py:RaisesAtImport", "'{spec}': importing {path} failed: RuntimeError: no licence server"),
    ("four_values.py:FourValues", f"four_values.py:FourValues: law returns 4 values, expected 5 {LAW}"),
    ("three_rates.py:ThreeRates",
     "three_rates.py:ThreeRates: law returns 3 rates, expected 2 (one per state slot: z_v, z_w)"),
    ("plain_python.py:PlainPython",
     "plain_python.py:PlainPython: law is a plain Python function, not a compiled one: decorate it with "
     "numba.njit(inline=\"always\", error_model=\"numpy\") (docs/extending.md)"),
    ("does_not_compile.py:DoesNotCompile",
     "does_not_compile.py:DoesNotCompile: law does not compile: Untyped global name '_feed_forward': "
     "Cannot determine Numba type of <class 'function'> (does_not_compile.py, line 31)"),
    ("raises_at_run.py:RaisesAtRun",
     "raises_at_run.py:RaisesAtRun: law raises (line 28): a compiled law must not raise, it would stop every "
     "run of a sweep; return math.nan instead (the run then diverges)"),
    ("raises_on_sample.py:RaisesOnSample",
     "raises_on_sample.py:RaisesOnSample: law raised LinAlgError on one sample: Matrix is singular to machine "
     "precision."),
]


def _one_error(err: str, notices: list[str]) -> str:
    """The one error line of ``err``; everything else on it is one notice per imported file."""
    lines = err.splitlines()
    assert "Traceback" not in err
    errors = [ln for ln in lines if ln.startswith("ddmr: error: ")]
    assert len(errors) == 1, err
    assert [ln for ln in lines if ln not in errors] == [NOTICE + n for n in notices], err
    return errors[0]


@pytest.mark.parametrize(("spec", "message"), CORPUS, ids=[c[0].partition(".")[0] for c in CORPUS])
def test_validate_a_misbehaving_plugin_named_absolutely(tmp_path, capsys, spec, message):
    file, _, cls = spec.partition(":")
    absolute = f"{PLUGINS / file}:{cls}"
    scenario = tmp_path / "scenario.toml"
    scenario.write_text(SCENARIO.read_text().replace('"good_p.py:GoodP"', json.dumps(absolute)))
    status, out, err = _cli(capsys, "validate", scenario)
    assert status == 2 and out == ""
    want = message.format(spec=absolute, path=PLUGINS / file)
    assert _one_error(err, [str(PLUGINS / file)]) == f"ddmr: error: {scenario}: controller.velocity_loop: {want}"
    assert _files(tmp_path) == {"scenario.toml"}


@pytest.mark.parametrize(("spec", "message"), CORPUS, ids=[c[0].partition(".")[0] for c in CORPUS])
def test_run_a_misbehaving_plugin_named_relatively(tmp_path, capsys, spec, message):
    # named relative to the scenario (tests/plugins/scenario.toml), through --set
    status, out, err = _cli(capsys, "run", SCENARIO, "--set", f"controller.velocity_loop={spec}",
                            "--out", tmp_path / "run")
    assert status == 2 and out == ""
    file = spec.partition(":")[0]
    want = message.format(spec=spec, path=PLUGINS / file)
    assert _one_error(err, [str(PLUGINS / file)]) == f"ddmr: error: {SCENARIO}: controller.velocity_loop: {want}"
    assert _files(tmp_path) == set()            # no results directory, no temporary one
    assert not (PLUGINS / "imported.txt").exists()


def test_a_sys_exit_in_user_code_is_never_the_commands_exit(capsys, monkeypatch):
    # main turns a SystemExit raised while a command runs (user code: a law run in Python,
    # a worker's) into one error line, exit 2; --help's own exit stays 0
    from ddmr import cli

    def exits(args):
        sys.exit(0)
    monkeypatch.setattr(cli.validate, "cmd_validate", exits)
    assert main(["validate", str(SCENARIO)]) == 2
    _, err = capsys.readouterr()
    assert err == "ddmr: error: user code called sys.exit(0) while ddmr ran; nothing was written\n"
    with pytest.raises(SystemExit) as done:
        main(["--help"])
    assert done.value.code == 0


def test_validate_says_it_loads_user_code_named_either_way(tmp_path, capsys):
    good = PLUGINS / "good_p.py"
    absolute = tmp_path / "absolute.toml"
    absolute.write_text(SCENARIO.read_text().replace('"good_p.py:GoodP"', json.dumps(f"{good}:GoodP")))
    for scenario in (SCENARIO, absolute):
        status, out, err = _cli(capsys, "validate", scenario)
        assert status == 0, err
        assert err == f"{NOTICE}{good}\n"           # once, the file absolute
        assert out == f"{scenario}: ok (user code: {good}:GoodP, imported; its law compiled and run on one sample)\n"
    # a scenario of ddmr's own loops imports nothing and says nothing of it
    status, out, err = _cli(capsys, "validate", PLUGINS.parents[1] / "src" / "ddmr" / "scenarios" /
                            "paper_nominal_pid.toml")
    assert status == 0 and NOTICE not in err


def test_a_law_that_returns_nan_is_a_divergence_not_an_error(tmp_path, capsys):
    out = tmp_path / "run"
    status, stdout, err = _cli(capsys, "run", SCENARIO, "--set", "controller.velocity_loop=nan_law.py:NanLaw",
                               "--out", out)
    assert status == 1, err                     # EXIT_DIVERGED, as for any run that diverges
    lines = [ln for ln in err.splitlines() if not ln.startswith("ddmr: compil")]
    assert lines[0] == f"{NOTICE}{PLUGINS / 'nan_law.py'}" and sum(ln.startswith(NOTICE) for ln in lines) == 1
    assert lines[-1].startswith(f"ddmr: error: {SCENARIO}: diverged at t = ") and "Traceback" not in err
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["status"] == "diverged"
    assert meta["plugin"]["name"] == "nan_law" and meta["plugin"]["file"] == str(PLUGINS / "nan_law.py")
    assert meta["plugin"]["sha256"] == hashlib.sha256((PLUGINS / "nan_law.py").read_bytes()).hexdigest()


# ---------------------------------------------------------------- reading results imports nothing

@pytest.fixture(scope="module")
def users_run(tmp_path_factory):
    """A run of a loop that writes ``imported.txt`` beside itself whenever it is imported,
    from a copy in a directory of its own: (that directory, the results directory, stderr)."""
    home = tmp_path_factory.mktemp("user")
    shutil.copy(PLUGINS / "writes_at_import.py", home / "writes_at_import.py")
    (home / "scenario.toml").write_text(SCENARIO.read_text().replace('"good_p.py:GoodP"',
                                                                     '"writes_at_import.py:WritesAtImport"'))
    run = home / "run"
    import contextlib
    import io
    err = io.StringIO()
    _forget_imports()
    with contextlib.redirect_stderr(err):
        status = main(["run", str(home / "scenario.toml"), "--out", str(run)])
    assert status == 0, err.getvalue()
    assert (home / "imported.txt").read_text() == "imported\n"         # run imported it, as it must
    (home / "imported.txt").unlink()
    return home, run, err.getvalue()


def _read_back(capsys, home: Path, run: Path):
    """report and animate of ``run``: each succeeds and writes its --out only."""
    before = _files(home)
    status, out, err = _cli(capsys, "report", run, "--out", home / "report.html")
    assert status == 0, err
    assert NOTICE not in err
    status, out, err = _cli(capsys, "animate", run, "--out", home / "run.gif")
    assert status == 0, err
    assert NOTICE not in err
    assert _files(home) == before | {"report.html", "run.gif"}     # imported.txt never appears
    assert not any(m.startswith("ddmr_user_") for m in sys.modules)
    return (home / "report.html").read_text()


def test_run_says_it_loads_user_code_and_stores_what_readers_need(users_run):
    home, run, err = users_run
    assert [ln for ln in err.splitlines() if ln.startswith(NOTICE)] == [f"{NOTICE}{home / 'writes_at_import.py'}"]
    plugin = json.loads((run / "metadata.json").read_text())["plugin"]
    assert plugin["spec"] == f"{home / 'writes_at_import.py'}:WritesAtImport"
    assert plugin["sha256"] == hashlib.sha256((home / "writes_at_import.py").read_bytes()).hexdigest()
    assert (plugin["name"], plugin["title"], plugin["state"]) == ("writes_at_import", "GP", ["z_v", "z_w"])
    assert plugin["parameters"]["kp"] == dict(unit="1/s", symbol="k_p", description="proportional gain",
                                              default=20.0)


def test_report_and_animate_import_nothing(users_run, tmp_path, capsys):
    home, run, _ = users_run
    copy = tmp_path / "home"
    shutil.copytree(home, copy)
    html = _read_back(capsys, copy, copy / "run")
    # drawn from what metadata.json stored of the loop: its title, its parameters' symbols and units
    assert "<th>controller</th><td colspan=1>KBBC + GP</td>" in html
    assert "<th>velocity-loop gains</th><td colspan=1>k_p = 20 1/s, k_i = 50 1/s²</td>" in html


def test_report_and_animate_after_the_loops_file_is_gone(users_run, tmp_path, capsys):
    home, run, _ = users_run
    copy = tmp_path / "home"
    shutil.copytree(home, copy)
    shutil.copytree(home / "run", tmp_path / "moved")       # the results, moved; the loop's file deleted
    (copy / "writes_at_import.py").unlink()
    html = _read_back(capsys, copy, tmp_path / "moved")
    assert "<th>controller</th><td colspan=1>KBBC + GP</td>" in html


def test_a_results_directory_edited_to_name_a_plugin_imports_nothing(tmp_path, capsys):
    # the attack of issue 21: a results directory (here one of ddmr's own loops) whose
    # scenario.toml is edited to name a file by its absolute path, with a section for it
    evil = tmp_path / "evil.py"
    shutil.copy(PLUGINS / "writes_at_import.py", evil)
    run = tmp_path / "run"
    status, _, err = _cli(capsys, "run", SCENARIO, "--set", "controller.velocity_loop=pid", "--out", run)
    assert status == 0, err
    text = (run / "scenario.toml").read_text()
    assert 'velocity_loop = "pid"' in text
    (run / "scenario.toml").write_text(text.replace('velocity_loop = "pid"', f'velocity_loop = "{evil}:Evil"')
                                       + "\n[controller.evil]\nkp = 3.0\nnote = \"not code\"\n")
    html = _read_back(capsys, tmp_path, run)
    assert not (tmp_path / "imported.txt").exists()
    assert "<th>controller</th><td colspan=1>KBBC + Evil</td>" in html          # the class's name: nothing stored
    # the section of a loop left unimported is plain data: anything else is one line, exit 2
    (run / "scenario.toml").write_text(text.replace('velocity_loop = "pid"', f'velocity_loop = "{evil}:Evil"')
                                       + "\n[controller.evil]\nkp = 3.0\n[controller.other]\nkp = 1.0\n")
    status, out, err = _cli(capsys, "report", run, "--out", tmp_path / "again.html")
    assert status == 2 and NOTICE not in err and "Traceback" not in err
    assert err == (f"ddmr: error: {run / 'scenario.toml'}: controller.other: unknown key (only the "
                   f"section of the velocity loop that runs, velocity_loop = '{evil}:Evil', may be here)\n")
    assert not (tmp_path / "imported.txt").exists() and not (tmp_path / "again.html").exists()


def test_a_sweep_over_a_misbehaving_loop_says_so_once(tmp_path, capsys):
    # the base runs ddmr's PID; the sweep's second controller is the broken loop: every draw
    # fails with the same problem, which concerns no drawn key, so it is one line, not one a draw
    shutil.copy(PLUGINS / "four_values.py", tmp_path)
    (tmp_path / "base.toml").write_text(SCENARIO.read_text().replace("good_p.py:GoodP", "pid"))
    (tmp_path / "sweep.toml").write_text(
        'scenario = "base.toml"\nruns = 20\ncontrollers = ["pid", "four_values.py:FourValues"]\n[parameters]\n'
        '"robot.chassis_mass_kg" = { dist = "uniform", low = 0.5, high = 0.8 }\n')
    status, out, err = _cli(capsys, "sweep", tmp_path / "sweep.toml", "--out", tmp_path / "out")
    errors = [line for line in err.splitlines() if not line.startswith(NOTICE)]
    assert status == 2 and errors == [
        f"ddmr: error: {tmp_path / 'sweep.toml'}: every draw with {tmp_path / 'four_values.py'}:FourValues (20 of 20): "
        f"controller.velocity_loop: four_values.py:FourValues: law returns 4 values, expected 5 {LAW}"], err
    assert not (tmp_path / "out").exists()


def test_a_loop_file_that_is_not_a_file_is_refused_unread(tmp_path, capsys):
    import os
    os.mkfifo(tmp_path / "fifo.py")                 # no writer: reading it would hang for ever
    (tmp_path / "s.toml").write_text(SCENARIO.read_text().replace("good_p.py:GoodP", "fifo.py:Loop"))
    status, out, err = _cli(capsys, "validate", tmp_path / "s.toml")
    assert status == 2 and err == (f"ddmr: error: {tmp_path / 's.toml'}: controller.velocity_loop: 'fifo.py:Loop': "
                                   f"{tmp_path / 'fifo.py'} is a FIFO (named pipe), not a Python file\n")
