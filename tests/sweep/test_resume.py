"""Damaged sweep directories: `ddmr sweep --resume` refuses what it cannot trust (one line
naming what changed, before any simulation, the directory left as it was) or recovers (the
damage named on stderr) to the undamaged sweep's result, byte for byte."""

import json
import os
import shutil
from pathlib import Path

import pytest

from ddmr.analysis.outputs import record
from ddmr.cli import main

BASE = """[simulation]
duration_s = 1.0
[controller.pid]
kp = 20.0
ki = 65.0
kd = 0.05
[[disturbances.payload]]
mass_kg = 1.0
time_s = 0.5
"""
SWEEP = """scenario = "base.toml"
runs = 3
seed = 11
[parameters]
"disturbances.payload[0].mass_kg" = { dist = "uniform", low = 0.0, high = 2.0 }
"simulation.initial_pose[2]" = { dist = "grid", values = [0.0, 0.3] }
"""


@pytest.fixture(scope="module")
def complete(tmp_path_factory):
    """A finished sweep: 6 draws x 2 controllers in chunks of 2 (pid 0-1, 2-3, 4-5; smc alike)."""
    root = tmp_path_factory.mktemp("resume")
    (root / "base.toml").write_text(BASE)
    (root / "sweep.toml").write_text(SWEEP)
    assert main(["sweep", str(root / "sweep.toml"), "--out", str(root / "full"), "--chunk-size", "2"]) == 0
    return root


@pytest.fixture
def damaged(complete, tmp_path):
    target = tmp_path / "d"
    shutil.copytree(complete / "full", target)
    return target


def _chunks(d: Path) -> list[Path]:
    return sorted((d / "chunks").glob("*.npz"))


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, (old, text)
    path.write_text(text.replace(old, new, 1))


def _json_edit(path: Path, **changes) -> None:
    doc = json.loads(path.read_text())
    doc.update(changes)
    path.write_text(json.dumps(doc))


def _snapshot(d: Path) -> dict:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


REFUSED = {
    "edited-seed": (lambda d: _edit(d / "sweep.toml", "seed = 11", "seed = 12"), [],
                    "sweep.toml changed since the sweep started (seed 11 -> 12); restore it to finish this sweep"),
    "edited-runs": (lambda d: _edit(d / "sweep.toml", "runs = 3", "runs = 4"), [],
                    "sweep.toml changed since the sweep started (runs 3 -> 4)"),
    "edited-distribution": (lambda d: _edit(d / "sweep.toml", "high = 2.0", "high = 2.5"), [],
                            'sweep.toml changed since the sweep started (parameters."disturbances.payload[0]'
                            '.mass_kg".high 2.0 -> 2.5)'),
    "edited-base": (lambda d: _edit(d / "base_scenario.toml", "kp = 20.0", "kp = 21.0"), [],
                    "base_scenario.toml changed since the sweep started (controller.pid.kp 20.0 -> 21.0)"),
    "unreadable-sweep-toml": (lambda d: (d / "sweep.toml").write_text("seed = = 3\n"), [],
                              "sweep.toml changed since the sweep started (it no longer reads: "),
    "missing-sweep-toml": (lambda d: (d / "sweep.toml").unlink(), [],
                           "sweep.toml is missing; it is what the sweep ran: restore it"),
    "missing-base": (lambda d: (d / "base_scenario.toml").unlink(), [], "base_scenario.toml is missing"),
    "missing-fingerprint": (lambda d: (d / "fingerprint.json").unlink(), [],
                            "fingerprint.json is missing, so what the sweep ran cannot be checked"),
    "damaged-fingerprint": (lambda d: (d / "fingerprint.json").write_text("{"), [],
                            "fingerprint.json is damaged, so what the sweep ran cannot be checked"),
    "edited-fingerprint": (lambda d: _json_edit(d / "fingerprint.json", fingerprint="0" * 64), [],
                           "fingerprint.json is damaged (its content does not match its fingerprint)"),
    "other-ddmr-version": (lambda d: _json_edit(d / "fingerprint.json", ddmr_version="0.0.1"), [],
                           "the sweep was started by ddmr 0.0.1 and this is ddmr"),
    "other-chunk-size": (lambda d: None, ["--chunk-size", "3"],
                         "--chunk-size 3, but the sweep was started with --chunk-size 2 (its chunks are runs "
                         "0-1, 2-...); leave --chunk-size out to resume with it"),
    "not-a-sweep": (lambda d: _json_edit(d / ".ddmr.json", kind="run"), [],
                    "not a sweep directory (it holds ddmr run results)"),
    "no-manifest": (lambda d: (d / ".ddmr.json").unlink(), [], "not a sweep directory (not a ddmr results directory)"),
}


@pytest.mark.parametrize("case", REFUSED, ids=list(REFUSED))
def test_resume_refuses_what_it_cannot_trust(case, damaged, capsys):
    damage, args, message = REFUSED[case]
    damage(damaged)
    before = _snapshot(damaged)
    capsys.readouterr()
    assert main(["sweep", "--resume", str(damaged), *args]) == 2
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and captured.err.startswith(f"ddmr: error: --resume {damaged}: ")
    assert message in captured.err, captured.err
    assert "Traceback" not in captured.err and "runs simulated" not in captured.out
    assert _snapshot(damaged) == before                   # nothing simulated, nothing changed


def _damaged_chunks(d):
    c = _chunks(d)
    shutil.copyfile(c[0], c[1])                          # a sound chunk copied over another
    c[2].write_bytes(c[2].read_bytes()[:300])            # cut short
    c[3].write_bytes(b"")                                # emptied
    c[4].write_bytes(os.urandom(5000))                   # random bytes
    return [f"{c[1].name}: damaged (its checksum does not match: changed or cut short since it was written); "
            "removed, its 2 runs are simulated again",
            f"{c[2].name}: damaged (its checksum does not match",
            f"{c[3].name}: damaged (empty); removed, its 2 runs are simulated again",
            f"{c[4].name}: damaged (its checksum does not match"]


def _misplaced_chunks(d):
    c = _chunks(d)
    # a sound chunk, its checksum intact, under the name of another chunk's runs
    wrong = c[1].with_name(c[1].name.split(".")[0] + "." + c[0].name.split(".")[1] + ".npz")
    c[1].unlink()
    shutil.copyfile(c[0], wrong)
    # and one under a name off the chunk grid
    stray = c[5].with_name("smc_0000000001-0000000003." + c[5].name.split(".")[1] + ".npz")
    shutil.copyfile(c[5], stray)
    # neither is a file ddmr wrote: left alone, and the missing chunk simulated again
    return [f"{wrong.name}: not a chunk of this sweep; left alone and ignored",
            f"{stray.name}: not a chunk of this sweep; left alone and ignored"]


def _leftovers(d):
    (d / "chunks" / "notes.txt").write_text("mine")
    (d / "chunks" / "extra.npz").write_bytes(b"not ours")
    # the temporaries of writes killed half-way: ddmr's own (its journal names them), removed
    # without a word; a user's file named like one stays
    for rel in ("chunks/.pid_0000000000-0000000002.npz.ddmr-abc12345.partial", ".runs.csv.ddmr-0badf00d.partial"):
        record(d, rel, partial=True)
        (d / rel).write_bytes(b"half")
    (d / ".notes.partial").write_text("mine")
    return ["chunks/extra.npz: not a chunk of this sweep; left alone and ignored",
            "chunks/notes.txt: not a chunk of this sweep; left alone and ignored"]


def _lost(d):
    for c in _chunks(d)[::2]:
        c.unlink()
    (d / "metadata.json").unlink()
    (d / "runs.csv").unlink()
    return []


RECOVERED = {
    "damaged-chunks": (_damaged_chunks, [], 8),
    "misplaced-chunks": (_misplaced_chunks, [], 2),
    "stray-files-and-killed-writes": (_leftovers, [], 0),
    "lost-chunks-and-tables": (_lost, [], 6),
    "same-sweep-file-and-chunk-size-given": (lambda d: [], ["{sweep}", "--chunk-size", "2"], 0),
}


@pytest.mark.parametrize("case", RECOVERED, ids=list(RECOVERED))
def test_resume_recovers_to_the_undamaged_result(case, complete, damaged, capsys):
    damage, args, resimulated = RECOVERED[case]
    notes = damage(damaged)
    args = [a.format(sweep=complete / "sweep.toml") for a in args]
    capsys.readouterr()
    assert main(["sweep", *args[:1], "--resume", str(damaged), *args[1:]]) == 0
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert all(line.startswith(f"ddmr: warning: {damaged}/chunks/") for line in lines), captured.err
    assert len(lines) == len(notes)
    for want in notes:
        assert any(want in line for line in lines), (want, captured.err)
    assert f"\n{resimulated} runs simulated" in captured.out
    for name in ("runs.csv", "summary.json"):
        assert (damaged / name).read_bytes() == (complete / "full" / name).read_bytes(), name
    strays = {"stray-files-and-killed-writes": ["extra.npz"], "misplaced-chunks": [n.split(": ")[0] for n in notes]}
    strays = strays.get(case, [])
    assert sorted(c.name for c in _chunks(damaged)) == sorted([c.name for c in _chunks(complete / "full")] + strays)
    assert [p.name for p in damaged.rglob("*.partial")] == ([".notes.partial"] if "stray" in case else [])
    if "stray" in case:
        assert (damaged / "chunks" / "notes.txt").read_text() == "mine"
        assert (damaged / ".notes.partial").read_text() == "mine"


def test_resume_with_another_sweep_file_is_refused(complete, damaged, tmp_path, capsys):
    other = tmp_path / "other.toml"
    other.write_text(SWEEP.replace("seed = 11", "seed = 5"))
    shutil.copyfile(complete / "base.toml", tmp_path / "base.toml")
    before = _snapshot(damaged)
    assert main(["sweep", str(other), "--resume", str(damaged)]) == 2
    assert capsys.readouterr().err == (f"ddmr: error: {other}: is not the sweep in {damaged} (seed 11 -> 5); resume "
                                       f"with `ddmr sweep --resume {damaged}` alone, or start a new sweep with "
                                       "--out NEW_DIR\n")
    (tmp_path / "base.toml").write_text(BASE.replace("kp = 20.0", "kp = 30.0"))
    other.write_text(SWEEP)
    assert main(["sweep", str(other), "--resume", str(damaged)]) == 2
    assert "(its base scenario: controller.pid.kp 20.0 -> 30.0)" in capsys.readouterr().err
    assert _snapshot(damaged) == before


def test_resume_refuses_a_directory_another_sweep_is_running_in(damaged, capsys):
    fcntl = pytest.importorskip("fcntl")
    fd = os.open(damaged / ".ddmr.lock", os.O_RDWR)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        assert main(["sweep", "--resume", str(damaged)]) == 2
        assert capsys.readouterr().err == (f"ddmr: error: --resume {damaged}: another ddmr command is writing in "
                                           "it now (a sweep running?); wait for it to finish\n")
        assert main(["sweep", str(damaged.parent / "x.toml"), "--out", str(damaged), "--force"]) == 2
        assert "another ddmr sweep is running in it now" in capsys.readouterr().err
    finally:
        os.close(fd)
