"""Interrupts and pipes (issue 9, item 12): Ctrl-C at any moment and a reader that goes
away (``ddmr ... | head``) end the command with one line or none, never a traceback."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

TEMPLATE = Path(__file__).resolve().parents[1] / "src" / "ddmr" / "scenarios" / "paper_nominal_pid.toml"
posix_only = pytest.mark.skipif(os.name != "posix", reason="needs POSIX signals and pipes")


# The installed command, as a user runs it. (Under ``python -m ddmr.cli`` CPython itself
# may re-raise a SIGINT at exit once a KeyboardInterrupt has passed through an extension
# module's import, whoever caught it: the status is then -SIGINT, the message the same.)
DDMR = Path(sys.executable).parent / ("ddmr.exe" if os.name == "nt" else "ddmr")


def _popen(args, cwd, **kw):
    # SIGINT back to its default in the child: a test runner started in the background may
    # have it ignored, and Python then keeps ignoring it.
    command = [str(DDMR)] if DDMR.exists() else [sys.executable, "-m", "ddmr.cli"]
    return subprocess.Popen([*command, *map(str, args)], cwd=cwd,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL), **kw)


@posix_only
@pytest.mark.parametrize("delay_s", [0.15, 0.4, 0.8, 1.5])
def test_ctrl_c_early_in_a_run_is_one_line_and_exit_130(tmp_path, delay_s):
    # within the first second and a half the command is importing numpy, numba, pydantic,
    # loading the compiled kernels or validating: wherever it is, one line and 130
    out = tmp_path / "res"
    proc = _popen(["run", TEMPLATE, "--out", out, "--set", "simulation.duration_s=200",
                   "--set", "output.figures=false"], tmp_path,
                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(delay_s)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert "Traceback" not in err, err
    assert err.splitlines() == ["ddmr: interrupted"], err
    assert proc.returncode == 130 or (not DDMR.exists() and proc.returncode == -signal.SIGINT)
    assert not out.exists()


@posix_only
@pytest.mark.parametrize("args", [["schema"], ["schema", "--markdown"], ["validate", TEMPLATE],
                                  ["run", TEMPLATE, "--out", "res", "--set", "simulation.duration_s=0.5",
                                   "--set", "output.figures=false"]],
                         ids=["schema", "schema-markdown", "validate", "run"])
def test_a_reader_that_goes_away_ends_the_command_quietly(tmp_path, args):
    proc = _popen(args, tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()                 # as `| head -0` does: every write now fails with EPIPE
    _, err = proc.communicate(timeout=120)
    assert err == b"", err.decode()
    assert proc.returncode == 141       # as a shell reports a process ended by SIGPIPE


def test_an_interrupt_that_python_wrapped_is_still_an_interrupt(monkeypatch, capsys):
    # a Ctrl-C inside a class body's __set_name__ (a dataclass field, while importing)
    # reaches main as a RuntimeError caused by the KeyboardInterrupt (CI saw this at 0.4 s)
    from types import SimpleNamespace

    from ddmr import cli

    def wrapped(_args):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise RuntimeError("Error calling __set_name__ on 'Field' instance") from exc

    def unrelated(_args):
        raise RuntimeError("a bug")

    for func, status in ((wrapped, 130), (unrelated, None)):
        parser = SimpleNamespace(parse_args=lambda argv, f=func: SimpleNamespace(func=f))
        monkeypatch.setattr(cli, "build_parser", lambda p=parser: p)
        if status is None:
            with pytest.raises(RuntimeError, match="a bug"):
                cli.main([])
            assert capsys.readouterr().err == ""
        else:
            assert cli.main([]) == status
            assert capsys.readouterr().err == "ddmr: interrupted\n"


def test_an_interrupt_in_a_callback_is_delivered_again(monkeypatch, capsys):
    # numba's compiler calls back into Python through ctypes; a Ctrl-C there cannot be
    # raised, Python prints "Exception ignored ... Traceback" and goes on (CI saw it at 1.5 s)
    import signal
    from types import SimpleNamespace

    from ddmr import cli
    sent = []
    monkeypatch.setattr(signal, "raise_signal", sent.append)
    cli._interrupt_again(SimpleNamespace(exc_value=KeyboardInterrupt(), exc_type=KeyboardInterrupt))
    assert sent == [signal.SIGINT] and capsys.readouterr().err == ""
    seen = []
    cli._interrupt_again(SimpleNamespace(exc_value=ValueError("x")), _default=seen.append)
    assert len(seen) == 1 and sent == [signal.SIGINT]
