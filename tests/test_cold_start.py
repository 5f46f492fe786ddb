"""The first run compiles the kernels: it says so on stderr, once, with how long it took;
and the commands that compile nothing start without numba, matplotlib or plotly."""

import subprocess
import sys

import pytest

import ddmr
from ddmr import _jit
from ddmr.cli import main


def test_a_run_that_compiles_says_so_before_and_after(tmp_path, capsys, monkeypatch):
    scen = tmp_path / "s.toml"
    scen.write_text("[simulation]\nduration_s = 0.2\n[output]\nfigures = false\n")
    monkeypatch.setattr(_jit, "will_compile", lambda dispatcher: True)     # as in a fresh cache
    assert main(["run", str(scen), "--out", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    assert err.count("ddmr: compiling the simulation kernels for this machine, once") == 1, err
    assert err.count("ddmr: compiled and cached the simulation kernels in ") == 1, err
    assert err.index("compiling") < err.index("compiled and cached")


def test_a_run_that_loads_them_says_nothing(tmp_path, capsys, monkeypatch):
    scen = tmp_path / "s.toml"
    scen.write_text("[simulation]\nduration_s = 0.2\n[output]\nfigures = false\n")
    assert main(["run", str(scen), "--out", str(tmp_path / "a")]) == 0     # compiled or loaded now
    capsys.readouterr()
    assert main(["run", str(scen), "--out", str(tmp_path / "b")]) == 0
    assert "compil" not in capsys.readouterr().err
    from ddmr.sim import loop
    assert not _jit.will_compile(loop.run_segment)


def test_the_library_alone_says_nothing(monkeypatch, capsys):
    monkeypatch.setattr(ddmr, "ANNOUNCE_COMPILES", False)
    monkeypatch.setattr(_jit, "will_compile", lambda dispatcher: True)
    with _jit.compile_notice(object()):
        pass
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("argv", [["--help"], ["schema"], ["validate", "SCENARIO"]])
def test_commands_that_compile_nothing_import_no_numba_matplotlib_or_plotly(argv):
    from importlib import resources
    scenario = str(resources.files("ddmr") / "scenarios" / "paper_nominal_pid.toml")
    argv = [scenario if a == "SCENARIO" else a for a in argv]
    code = ("import sys\nfrom ddmr.cli import main\ntry:\n    rc = main(%r)\nexcept SystemExit as e:\n    rc = e.code\n"
            "print([m for m in ('numba', 'matplotlib', 'plotly', 'pyarrow') if m in sys.modules], rc)" % argv)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.stdout.strip().splitlines()[-1] == "[] 0", (res.stdout[-500:], res.stderr[-500:])


def test_python_m_ddmr_is_the_ddmr_command():
    from importlib import resources
    scenario = str(resources.files("ddmr") / "scenarios" / "paper_nominal_pid.toml")
    res = subprocess.run([sys.executable, "-m", "ddmr", "validate", scenario], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0 and "ok" in res.stdout.lower(), (res.stdout[-500:], res.stderr[-500:])
    bad = subprocess.run([sys.executable, "-m", "ddmr", "nonsense"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr, bad.stderr[-500:]
