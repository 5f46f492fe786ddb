"""Paths that are not regular files (issue 21, item 6): a FIFO with no writer, ``/dev/zero``
(a character device that never ends), a directory. Everywhere ddmr reads a path the user
names (scenario and sweep files and a sweep's base, waypoint CSVs, ``plant --inputs``, the
files of a results directory) each is refused unread: one line, exit 2, nothing written.

The commands run in a subprocess with a timeout and a memory bound, so that a regression (a
FIFO opened for reading blocks for ever; ``/dev/zero`` read whole grows without end) fails
the test instead of hanging it or filling the machine.
"""

import json
import os
import resource
import shutil
import subprocess
import sys
import threading
from importlib import resources
from pathlib import Path

import pytest

from ddmr._files import FileReadError, open_regular, read_limited
from ddmr.cli import main

pytestmark = pytest.mark.skipif(not hasattr(os, "mkfifo") or not os.path.exists("/dev/zero"),
                                reason="needs FIFOs and /dev/zero (POSIX)")

TEMPLATE = Path(str(resources.files("ddmr") / "scenarios" / "paper_nominal_pid.toml"))
TIMEOUT_S = 120
MEMORY_BYTES = 4 * 2**30          # the commands need far less; /dev/zero read whole needs all there is
FIFO = "is a FIFO (named pipe), not"
CHAR = "is a character device, not"
DIR = "is a directory, not"


def _bounded_memory():
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_BYTES, MEMORY_BYTES))


def ddmr(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    """``python -m ddmr ARGS`` in ``cwd``, bounded in time and memory (a hang fails)."""
    env = {**os.environ, "COLUMNS": "200"}
    try:
        return subprocess.run([sys.executable, "-m", "ddmr", *args], cwd=cwd, capture_output=True, text=True,
                              timeout=TIMEOUT_S, preexec_fn=_bounded_memory, env=env, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        pytest.fail(f"ddmr {' '.join(args)}: still running after {TIMEOUT_S} s: it hangs")


def snapshot(root: Path) -> dict:
    """Every entry under ``root`` and, for regular files, their bytes (FIFOs are not opened)."""
    return {str(p.relative_to(root)): (p.read_bytes() if p.is_file() and not p.is_symlink() else p.lstat().st_mode)
            for p in sorted(root.rglob("*"))}


def refused(cwd: Path, args: list[str], message: str) -> str:
    before = snapshot(cwd)
    r = ddmr(cwd, *args)
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("ddmr: error: "), r.stderr
    assert r.stderr == f"ddmr: error: {message}\n", r.stderr
    assert r.stdout == ""
    assert snapshot(cwd) == before, "nothing may be written"
    return r.stderr


def _non_files(d: Path, stem: str, suffix: str) -> dict[str, str]:
    """A FIFO, a link to /dev/zero and a directory named ``stem-KIND.suffix`` in ``d``."""
    names = {"fifo": f"{stem}-fifo{suffix}", "zero": f"{stem}-zero{suffix}", "dir": f"{stem}-dir{suffix}"}
    os.mkfifo(d / names["fifo"])
    (d / names["zero"]).symlink_to("/dev/zero")
    (d / names["dir"]).mkdir()
    return names


WHAT = {"fifo": FIFO, "zero": CHAR, "dir": DIR}


# ---------------------------------------------------------------- the one helper

def test_read_limited_refuses_a_fifo_without_blocking(tmp_path):
    fifo = tmp_path / "f"
    os.mkfifo(fifo)
    released = []

    def release():              # were the reader to block, a writer would set it free (and the test fail)
        import time
        time.sleep(10)
        try:
            fd = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)
        except OSError:
            return
        released.append(True)
        os.close(fd)
    threading.Thread(target=release, daemon=True).start()
    with pytest.raises(FileReadError) as info:
        read_limited(fifo, 100, "a scenario file")
    assert not released
    assert info.value.kind == "not-regular"
    assert str(info.value) == f"{fifo}: is a FIFO (named pipe), not a scenario file"


@pytest.mark.parametrize("path, kind, reason", [
    ("/dev/zero", "not-regular", "is a character device, not a file"),
    ("/dev/null", "not-regular", "is a character device, not a file"),
    ("DIR", "not-regular", "is a directory, not a file"),
    ("missing", "missing", "no such file"),
    ("big", "too-large", "11 bytes is larger than the limit for a file (10 bytes)"),
])
def test_read_limited_refuses_what_is_not_a_small_regular_file(tmp_path, path, kind, reason):
    (tmp_path / "DIR").mkdir()
    (tmp_path / "big").write_bytes(b"x" * 11)
    full = tmp_path / path if not path.startswith("/") else Path(path)
    with pytest.raises(FileReadError) as info:
        read_limited(full, 10)
    assert (info.value.kind, info.value.reason) == (kind, reason)


def test_read_limited_follows_links_to_regular_files(tmp_path):
    (tmp_path / "real").write_bytes(b"0123456789")
    (tmp_path / "link").symlink_to(tmp_path / "real")
    assert read_limited(tmp_path / "link", 10) == b"0123456789"
    with open_regular(tmp_path / "link") as fh:
        assert fh.read() == b"0123456789"


# ---------------------------------------------------------------- ddmr validate

@pytest.mark.parametrize("kind", ["fifo", "zero", "dir"])
def test_validate_a_scenario_that_is_not_a_file(tmp_path, kind):
    names = _non_files(tmp_path, "scenario", ".toml")
    refused(tmp_path, ["validate", names[kind]], f"{names[kind]}: {WHAT[kind]} a scenario file")


@pytest.mark.parametrize("kind", ["fifo", "zero", "dir"])
def test_validate_a_sweep_whose_base_is_not_a_file(tmp_path, kind):
    names = _non_files(tmp_path, "base", ".toml")
    (tmp_path / "sweep.toml").write_text(f'scenario = "{names[kind]}"\nruns = 2\n')
    refused(tmp_path, ["validate", "sweep.toml"], f"{names[kind]}: {WHAT[kind]} a scenario file")
    refused(tmp_path, ["sweep", "sweep.toml", "--out", "out"], f"{names[kind]}: {WHAT[kind]} a scenario file")


@pytest.mark.parametrize("kind", ["fifo", "zero", "dir"])
def test_validate_a_waypoint_file_that_is_not_a_file(tmp_path, kind):
    names = _non_files(tmp_path, "path", ".csv")
    # duration_s = "auto" too: the broken waypoint file is the one problem named (issue 21, item 10)
    (tmp_path / "wp.toml").write_text(f'[trajectory]\nkind = "waypoints"\nfile = "{names[kind]}"\n'
                                      '[simulation]\nduration_s = "auto"\n')
    message = f"wp.toml: trajectory.file: waypoint file {names[kind]}: {WHAT[kind]} a waypoint CSV file"
    refused(tmp_path, ["validate", "wp.toml"], message)
    # and in a sweep's base scenario
    (tmp_path / "sweep.toml").write_text('scenario = "wp.toml"\nruns = 2\n')
    refused(tmp_path, ["validate", "sweep.toml"], message)


def test_a_missing_waypoint_file_is_one_line_too(tmp_path):
    (tmp_path / "wp.toml").write_text('[trajectory]\nkind = "waypoints"\nfile = "nope.csv"\n'
                                      '[simulation]\nduration_s = "auto"\n')
    refused(tmp_path, ["validate", "wp.toml"], "wp.toml: trajectory.file: no such waypoint file: nope.csv")


# ---------------------------------------------------------------- ddmr plant --inputs

@pytest.mark.parametrize("kind", ["fifo", "zero", "dir"])
def test_plant_inputs_that_are_not_a_file(tmp_path, kind):
    names = _non_files(tmp_path, "inputs", ".csv")
    refused(tmp_path, ["plant", "--inputs", names[kind], "--out", "states.csv"],
            f"--inputs {names[kind]}: {WHAT[kind]} a CSV file")


def test_plant_inputs_that_are_a_parquet_file(tmp_path):
    pa = pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq
    pq.write_table(pa.table({"t": [0.0, 1.0], "u_R": [0.0, 1.0], "u_L": [0.0, 1.0]}), tmp_path / "x.parquet")
    refused(tmp_path, ["plant", "--inputs", "x.parquet", "--out", "states.csv"],
            "--inputs x.parquet: looks like a Parquet file, not CSV text; give the inputs as comma-separated "
            "text (a header t,u_R,u_L or t,tau_R,tau_L, then numbers)")


# ---------------------------------------------------------------- ddmr report

@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    base = tmp_path_factory.mktemp("run")
    assert main(["run", str(TEMPLATE), "--out", str(base / "ok"), "--set", "simulation.duration_s=1",
                 "--set", "output.figures=false", "--set", "output.csv=true"]) == 0
    assert (base / "ok" / "timeseries.parquet").exists() and (base / "ok" / "timeseries.csv").exists()
    return base / "ok"


@pytest.mark.parametrize("name, kind, what", [
    ("metadata.json", "fifo", "a JSON file"),
    ("metadata.json", "zero", "a JSON file"),
    ("metadata.json", "dir", "a JSON file"),
    ("metrics.json", "fifo", "a JSON file"),
    ("scenario.toml", "fifo", "a scenario file"),
    ("scenario.toml", "zero", "a scenario file"),
    ("timeseries.parquet", "fifo", "a time series"),
    ("timeseries.parquet", "zero", "a time series"),
    ("timeseries.csv", "fifo", "a time series"),
])
def test_report_on_a_results_directory_holding_a_non_file(tmp_path, run_dir, name, kind, what):
    d = tmp_path / "results"
    shutil.copytree(run_dir, d)
    if name == "timeseries.csv":
        (d / "timeseries.parquet").unlink()        # (read first when there is one)
    (d / name).unlink()
    if kind == "fifo":
        os.mkfifo(d / name)
    elif kind == "zero":
        (d / name).symlink_to("/dev/zero")
    else:
        (d / name).mkdir()
    refused(tmp_path, ["report", "results", "--out", "report.html"], f"results/{name}: {WHAT[kind]} {what}")
    assert json.loads((run_dir / "metadata.json").read_text())["status"] == "ok"
