"""Outputs: ddmr never removes a file it did not write (issue 9, item 1 and 11).

The data-loss test runs every command that writes, against every kind of destination a
user may already have (a directory of their own, the current directory, a results
directory with a file of theirs added, a file, an input of the command), with and
without ``--force``, and checks afterwards that every file of the user's is still there,
byte for byte.
"""

import contextlib
import hashlib
import json
import os
import re
import shutil
import threading
from pathlib import Path

import pytest

from ddmr.analysis.outputs import (MANIFEST, OutputError, atomic_file, hold, is_held, output_directory,
                                   output_file, read_manifest)
from ddmr.cli import main

TEMPLATE = Path(__file__).resolve().parents[2] / "src" / "ddmr" / "scenarios" / "paper_nominal_pid.toml"
QUICK = ["--set", "simulation.duration_s=0.5", "--set", "output.figures=false"]


def snapshot(root: Path) -> dict[str, str]:
    """Every file under ``root`` (hidden ones included) and the sha256 of its bytes."""
    return {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


# ---------------------------------------------------------------------------- the library

def test_a_results_directory_lists_exactly_what_it_holds(tmp_path):
    with output_directory(tmp_path / "res", kind="run") as target:
        (target.tmp / "a.txt").write_text("a")
        (target.tmp / "sub").mkdir()
        (target.tmp / "sub" / "b.txt").write_text("b")
    manifest = read_manifest(tmp_path / "res")
    assert manifest["kind"] == "run" and manifest["dirs"] == {"sub"}
    assert manifest["files"] == {"a.txt": {(1, hashlib.sha256(b"a").hexdigest())},
                                 "sub/b.txt": {(1, hashlib.sha256(b"b").hexdigest())}}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]
    assert not target.replaced


def test_an_exception_inside_leaves_everything_as_it_was(tmp_path):
    with output_directory(tmp_path / "res", kind="run") as target:
        (target.tmp / "a.txt").write_text("first")
    before = snapshot(tmp_path)
    with pytest.raises(RuntimeError):
        with output_directory(tmp_path / "res", kind="run", force=True) as target:
            (target.tmp / "a.txt").write_text("second")
            raise RuntimeError("boom")
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("user_file", ["notes.txt", "sub/deeper/notes.txt", ".hidden"])
def test_replacing_refuses_a_results_directory_with_a_file_of_the_user(tmp_path, user_file):
    with output_directory(tmp_path / "res", kind="run") as target:
        (target.tmp / "a.txt").write_text("a")
    (tmp_path / "res" / user_file).parent.mkdir(parents=True, exist_ok=True)
    (tmp_path / "res" / user_file).write_text("mine")
    before = snapshot(tmp_path)
    with pytest.raises(OutputError, match=f"holds files ddmr did not write, or that changed since \\({user_file}\\)"):
        with output_directory(tmp_path / "res", kind="run", force=True):
            pytest.fail("must refuse before the work")
    assert snapshot(tmp_path) == before


def test_a_file_that_appears_while_working_is_kept(tmp_path):
    with output_directory(tmp_path / "res", kind="run") as target:
        (target.tmp / "a.txt").write_text("a")
    with pytest.raises(OutputError, match="did not write"):
        with output_directory(tmp_path / "res", kind="run", force=True) as target:
            (tmp_path / "res" / "late.txt").write_text("mine")     # the user, meanwhile
            (target.tmp / "a.txt").write_text("b")
    assert (tmp_path / "res" / "late.txt").read_text() == "mine"
    assert (tmp_path / "res" / "a.txt").read_text() == "a"


def test_files_written_later_are_journaled_and_replaced_only_while_unchanged(tmp_path):
    with output_directory(tmp_path / "sw", kind="sweep") as target:
        (target.tmp / "chunks").mkdir()
    atomic_file(tmp_path / "sw" / "chunks" / "pid_000.npz", lambda p: p.write_bytes(b"x"), root=tmp_path / "sw")
    atomic_file(tmp_path / "sw" / "runs.csv", lambda p: p.write_bytes(b"1"), root=tmp_path / "sw")
    atomic_file(tmp_path / "sw" / "runs.csv", lambda p: p.write_bytes(b"22"), root=tmp_path / "sw")
    manifest = read_manifest(tmp_path / "sw")
    assert manifest["files"]["chunks/pid_000.npz"] == {(1, hashlib.sha256(b"x").hexdigest())}
    assert len(manifest["files"]["runs.csv"]) == 2                # both versions ddmr wrote
    (tmp_path / "sw" / "chunks" / "pid_000.npz").write_bytes(b"y")    # the user edits ddmr's file: it is theirs
    with pytest.raises(OutputError, match=r"did not write, or that changed since \(chunks/pid_000.npz\)"):
        with output_directory(tmp_path / "sw", kind="sweep", force=True):
            pytest.fail("must refuse before the work")
    (tmp_path / "sw" / "chunks" / "pid_000.npz").write_bytes(b"x")    # as ddmr wrote it again
    with output_directory(tmp_path / "sw", kind="sweep", force=True) as target:
        (target.tmp / "new.txt").write_text("n")
    assert snapshot(tmp_path / "sw").keys() == {MANIFEST, "new.txt"}


# a user's files named like ddmr's own, and the ways a results directory can hold something else
USER_FILES = {
    "png_in_figures": "figures/my_annotated.png",
    "deeper_figures": "figures/paper/fig1.png",
    "npz_in_chunks": "chunks/my_backup.npz",
    "hidden_partial": ".notes.partial",
    "partial_like_ddmr": ".runs.csv.ddmr-0123abcd.partial",
    "metadata_named": "figures/metadata.json",
}


def _add_user_file(directory: Path, kind: str) -> str:
    """Put a user's file into a results directory; returns what a refusal names."""
    if kind == "edited":
        victim = next(p for p in sorted(directory.rglob("*")) if p.is_file() and not p.name.startswith("."))
        victim.write_bytes(victim.read_bytes() + b"\n# my note\n")
        return victim.relative_to(directory).as_posix()
    if kind == "symlink":
        (directory / "figures").mkdir(exist_ok=True)
        (directory / "figures" / "link.png").symlink_to(directory.parent / "elsewhere.png")
        return "figures/link.png"
    if kind == "empty_dir":
        (directory / "figures" / "mine").mkdir(parents=True)
        return "figures/mine/"
    rel = USER_FILES[kind]
    (directory / rel).parent.mkdir(parents=True, exist_ok=True)
    (directory / rel).write_bytes(b"mine")
    return rel


def test_a_manifest_of_patterns_or_without_checksums_replaces_nothing(tmp_path):
    # a hand-made (or an older ddmr's) manifest of glob patterns: nothing it names can be checked
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.txt").write_text("precious")
    (mine / MANIFEST).write_text(json.dumps({"kind": "run", "files": [], "patterns": ["*"]}))
    with pytest.raises(OutputError, match="lists no checksums"):
        with output_directory(mine, kind="run", force=True):
            pytest.fail("must refuse before the work")
    assert (mine / "thesis.txt").read_text() == "precious"
    # a real manifest copied into a user's directory: their files are not the ones it lists
    with output_directory(tmp_path / "res", kind="run") as target:
        (target.tmp / "thesis.txt").write_text("ddmr's")
    (mine / MANIFEST).write_bytes((tmp_path / "res" / MANIFEST).read_bytes())
    with pytest.raises(OutputError, match=r"did not write, or that changed since \(thesis.txt\)"):
        with output_directory(mine, kind="run", force=True):
            pytest.fail("must refuse before the work")
    assert (mine / "thesis.txt").read_text() == "precious"


@pytest.mark.parametrize("kind", [*USER_FILES, "edited", "symlink", "empty_dir"])
def test_force_refuses_a_results_directory_holding_anything_ddmr_did_not_write(tmp_path, kind):
    with output_directory(tmp_path / "res", kind="sweep") as target:
        (target.tmp / "figures").mkdir()
        (target.tmp / "chunks").mkdir()
        (target.tmp / "figures" / "fig1.png").write_bytes(b"png")
        (target.tmp / "runs.csv").write_text("a,b\n")
    (tmp_path / "elsewhere.png").write_bytes(b"not in the directory")
    named = _add_user_file(tmp_path / "res", kind)
    before = snapshot(tmp_path)
    links = {p for p in (tmp_path / "res").rglob("*") if p.is_symlink()}
    with pytest.raises(OutputError, match=f"did not write, or that changed since \\({re.escape(named)}\\)"):
        with output_directory(tmp_path / "res", kind="sweep", force=True):
            pytest.fail("must refuse before the work")
    assert snapshot(tmp_path) == before
    assert {p for p in (tmp_path / "res").rglob("*") if p.is_symlink()} == links


def test_a_directory_a_running_command_holds_is_never_replaced(tmp_path):
    with output_directory(tmp_path / "sw", kind="sweep") as target:
        fd = hold(target.tmp)
    try:
        assert is_held(tmp_path / "sw")
        with pytest.raises(OutputError, match="another ddmr command is writing it now"):
            with output_directory(tmp_path / "sw", kind="run", force=True):
                pytest.fail("must refuse before the work")
    finally:
        os.close(fd)
    assert not is_held(tmp_path / "sw")
    with output_directory(tmp_path / "sw", kind="run", force=True) as target:
        pass
    assert target.replaced


def test_an_out_that_is_a_symlink_is_resolved_before_the_work(tmp_path):
    (tmp_path / "real").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "real")
    with output_directory(tmp_path / "link", kind="run") as target:
        (target.tmp / "a.txt").write_text("1")
    assert (tmp_path / "real" / "a.txt").read_text() == "1" and (tmp_path / "link").is_symlink()
    with output_directory(tmp_path / "link", kind="run", force=True) as target:
        (target.tmp / "a.txt").write_text("2")
    assert target.replaced and (tmp_path / "real" / "a.txt").read_text() == "2"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "real"]      # no .real.old-* left


def test_writing_into_a_results_directory_never_goes_through_a_link(tmp_path):
    with output_directory(tmp_path / "sw", kind="sweep") as target:
        (target.tmp / "figures").mkdir()
    (tmp_path / "mine").mkdir()
    (tmp_path / "sw" / "figures").rmdir()
    (tmp_path / "sw" / "figures").symlink_to(tmp_path / "mine")
    with pytest.raises(OutputError, match="figures is not a directory ddmr made"):
        atomic_file(tmp_path / "sw" / "figures" / "a.png", lambda p: p.write_bytes(b"x"), root=tmp_path / "sw")
    assert list((tmp_path / "mine").iterdir()) == []


def test_an_empty_directory_of_the_user_is_used(tmp_path):
    (tmp_path / "empty").mkdir()
    with output_directory(tmp_path / "empty", kind="run") as target:
        (target.tmp / "a.txt").write_text("a")
    assert (tmp_path / "empty" / "a.txt").read_text() == "a" and not target.replaced


def test_one_writer_at_a_time(tmp_path):
    with output_directory(tmp_path / "res", kind="run"):
        with pytest.raises(OutputError, match="another ddmr command is writing it now"):
            with output_directory(tmp_path / "res", kind="run", force=True):
                pytest.fail("a second writer must be refused")
    with output_file(tmp_path / "f.csv") as target:
        target.tmp.write_text("1")
        with pytest.raises(OutputError, match="another ddmr command is writing it now"):
            with output_file(tmp_path / "f.csv", force=True):
                pytest.fail("a second writer must be refused")
    assert (tmp_path / "f.csv").read_text() == "1"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.csv", "res"]


def test_racing_writers_one_wins_the_others_refuse(tmp_path):
    # eight threads try to claim the same directory at once, each holding its claim
    # until every thread has tried: exactly one may hold it
    barrier, results = threading.Barrier(8), []

    def writer(i):
        try:
            with output_directory(tmp_path / "res", kind="run", force=True) as target:
                (target.tmp / "who.txt").write_text(str(i))
                barrier.wait(timeout=30)
            results.append("won")
        except OutputError as exc:
            results.append(str(exc))
            barrier.wait(timeout=30)

    threads = [threading.Thread(target=writer, args=(i,)) for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert results.count("won") == 1, results
    assert all("another ddmr command is writing it now" in r for r in results if r != "won")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]


def test_a_claim_left_by_a_killed_command_is_cleared(tmp_path):
    stale = tmp_path / ".res.partial"
    stale.mkdir()
    (stale / ".lock").write_text("")
    (stale / "timeseries.csv").write_text("half")
    with output_directory(tmp_path / "res", kind="run") as target:
        (target.tmp / "a.txt").write_text("a")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]
    (tmp_path / ".f.csv.partial").write_text("half")
    with output_file(tmp_path / "f.csv") as target:
        target.tmp.write_text("1")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.csv", "res"]


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0, reason="root may write anywhere")
def test_a_read_only_parent_is_refused_before_the_work(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        with pytest.raises(OutputError, match="cannot write in .*permission denied"):
            with output_directory(ro / "res", kind="run"):
                pytest.fail("refused before the work")
    finally:
        ro.chmod(0o755)


def test_a_parent_that_cannot_be_written_is_refused_before_the_work(tmp_path, monkeypatch):
    # as root a chmod does not stop writing: ask the OS's answer directly
    monkeypatch.setattr(os, "access", lambda path, mode: False)
    with pytest.raises(OutputError, match="cannot write in .*permission denied"):
        with output_directory(tmp_path / "res", kind="run"):
            pytest.fail("refused before the work")
    with pytest.raises(OutputError, match="cannot write in .*permission denied"):
        with output_file(tmp_path / "f.csv"):
            pytest.fail("refused before the work")
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------- the commands

def _plant_csv(path: Path) -> Path:
    path.write_text("t,u_R,u_L\n0,1,1\n0.1,1,1\n")
    return path


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("made") / "run"
    assert main(["run", str(TEMPLATE), "--out", str(out), *QUICK]) == 0
    return out


def _commands(out: Path, inputs: Path, run_dir: Path):
    """Every command that writes, aimed at ``out``."""
    return {
        "run": ["run", str(TEMPLATE), "--out", str(out), *QUICK],
        "reproduce": ["reproduce", "--out", str(out)],
        "sweep": ["sweep", str(inputs / "sweep.toml"), "--out", str(out)],
        "plant": ["plant", "--inputs", str(inputs / "in.csv"), "--out", str(out)],
        "report": ["report", str(run_dir), "--out", str(out)],
        "animate": ["animate", str(run_dir), "--out", str(out), "--fps", "2"],
        "init": ["init", str(out)],
        "compare": ["compare", str(TEMPLATE), "--controllers", "kbbc+pid", "--out", str(out), *QUICK,
                    "--set", "metrics.late_after_s=0.2"],
        "analyze": ["analyze", str(TEMPLATE), "--no-period-search", "--figures", str(out)],
        "tune": ["tune", str(TEMPLATE), "--loop", "smc", "--robust", str(inputs / "sweep.toml"), "--trials", "1",
                 "--held-out", "1", "--set", "simulation.duration_s=0.5", "--set", "metrics.late_after_s=0.2",
                 "--out", str(out)],
    }


def _user_tree(root: Path) -> Path:
    """A user's files: a project with a scenario, notes and data, and the inputs."""
    (root / "project" / "data").mkdir(parents=True)
    (root / "project" / "thesis.txt").write_text("precious")
    (root / "project" / "data" / "measurements.csv").write_text("t,x\n0,1\n")
    (root / "project" / ".git").mkdir()
    (root / "project" / ".git" / "HEAD").write_text("ref: refs/heads/main\n")
    (root / "notes.html").write_text("<p>mine</p>")
    (root / "notes.gif").write_bytes(b"GIF89a mine")
    inputs = root / "inputs"
    inputs.mkdir()
    _plant_csv(inputs / "in.csv")
    (inputs / "base.toml").write_text("[simulation]\nduration_s = 0.5\n")
    (inputs / "sweep.toml").write_text('scenario = "base.toml"\nruns = 1\ncontrollers = ["pid"]\n')
    return inputs


@pytest.mark.parametrize("force", [False, True], ids=["plain", "force"])
@pytest.mark.parametrize("command", ["run", "reproduce", "sweep", "plant", "report", "animate", "init", "compare",
                                     "analyze", "tune"])
@pytest.mark.parametrize("where", ["user_dir", "cwd", "parent_of_cwd", "user_file", "input",
                                   "results_dir_with_user_file"])
def test_no_command_ever_removes_a_file_it_did_not_write(tmp_path, monkeypatch, capsys, run_dir,
                                                         command, where, force):
    inputs = _user_tree(tmp_path)
    monkeypatch.chdir(tmp_path / "project")
    if where == "results_dir_with_user_file":
        target = tmp_path / "results"
        assert main(["run", str(TEMPLATE), "--out", str(target), *QUICK]) == 0
        (target / "my_notes.txt").write_text("mine")
    else:
        target = {"user_dir": tmp_path / "project", "cwd": Path("."), "parent_of_cwd": Path(".."),
                  "user_file": tmp_path / ("notes.gif" if command == "animate" else "notes.html"),
                  "input": inputs / "in.csv"}[where]
    mine = {k: v for k, v in snapshot(tmp_path).items()
            if not k.startswith("results/") or k == "results/my_notes.txt"}
    # the one replacement asked for: --force on a file output, named as such, not an input
    replaced = None
    if force and where in ("user_file", "input") and not (command == "plant" and where == "input"):
        suffix_ok = {"report": ".html", "animate": ".gif"}.get(command, target.suffix) == target.suffix
        if command in ("plant", "report", "animate", "init") and suffix_ok:
            replaced = target.relative_to(tmp_path).as_posix()
    capsys.readouterr()
    args = _commands(target, inputs, run_dir)[command] + (["--force"] if force else [])
    rc = main(args)
    captured = capsys.readouterr()
    after = snapshot(tmp_path)
    lost = [k for k, digest in mine.items() if after.get(k) != digest and k != replaced]
    assert not lost, f"{command} --out {where}: lost or changed {lost} (rc={rc}, {captured.err})"
    if replaced:
        assert rc == 0 and after[replaced] != mine[replaced], captured.err
        assert f"replaced {target}" in captured.out
    else:
        err = captured.err
        assert rc == 2 and err.count("\n") == 1 and err.startswith("ddmr: error: "), (rc, err)
        assert "Traceback" not in err


def test_replacing_needs_force_and_says_replaced(tmp_path, capsys):
    out = tmp_path / "out.csv"
    inp = _plant_csv(tmp_path / "in.csv")
    assert main(["plant", "--inputs", str(inp), "--out", str(out)]) == 0
    assert capsys.readouterr().out.startswith(f"wrote {out}")
    assert main(["plant", "--inputs", str(inp), "--out", str(out)]) == 2
    assert "exists; use --force to replace it" in capsys.readouterr().err
    assert main(["plant", "--inputs", str(inp), "--out", str(out), "--force"]) == 0
    assert capsys.readouterr().out.startswith(f"replaced {out}")


def test_run_without_out_never_replaces_an_earlier_run(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    for _ in range(2):
        assert main(["run", str(TEMPLATE), *QUICK]) == 0
    out = capsys.readouterr().out
    assert "wrote ddmr-runs/paper-nominal-pid/" in out
    assert "wrote ddmr-runs/paper-nominal-pid-2/" in out
    assert sorted(p.name for p in (tmp_path / "ddmr-runs").iterdir()) == [
        "paper-nominal-pid", "paper-nominal-pid-2"]


def test_a_file_in_the_way_of_out_is_one_line_before_simulating(tmp_path, capsys):
    (tmp_path / "afile.txt").write_text("mine")
    assert main(["run", str(TEMPLATE), "--out", str(tmp_path / "afile.txt" / "sub"), *QUICK]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "afile.txt is a file, not a directory" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile.txt"]


def test_the_manifest_of_a_reproduction_and_a_run_agree_with_their_files(run_dir):
    manifest = json.loads((run_dir / MANIFEST).read_text())
    files = {k for k in snapshot(run_dir) if k != MANIFEST}
    assert set(manifest["files"]) == files
    assert set(json.loads((run_dir / "metadata.json").read_text())["files"]) == files


DIRECTORY_COMMANDS = ["run", "reproduce", "sweep", "compare", "analyze", "tune"]


@pytest.mark.parametrize("command", DIRECTORY_COMMANDS)
def test_force_on_every_command_keeps_files_named_like_ddmrs_own(tmp_path, capsys, run_dir, command):
    # each command's own results, then a user's files named like the ones it writes (and one
    # of its own files edited): --force refuses, naming them, and changes nothing; once they
    # are gone, --force replaces the directory and says so
    inputs = _user_tree(tmp_path)
    out = tmp_path / "results"
    args = _commands(out, inputs, run_dir)[command]
    assert main(args) == 0, capsys.readouterr().err
    kinds = ["png_in_figures", "deeper_figures", "npz_in_chunks", "hidden_partial", "partial_like_ddmr",
             "metadata_named", "edited"]
    for kind in kinds:
        named = _add_user_file(out, kind)
        before = snapshot(tmp_path)
        capsys.readouterr()
        assert main(args + ["--force"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "did not write, or that changed since" in err and named in err, (kind, err)
        assert snapshot(tmp_path) == before, kind
        if kind == "edited":
            break
        (out / USER_FILES[kind]).unlink()
        with contextlib.suppress(OSError):
            (out / USER_FILES[kind]).parent.rmdir()      # figures/paper/, made for the user's file
    victim = err.split("(")[1].split(")")[0]
    shutil.rmtree(out)
    assert main(args) == 0
    assert main(args + ["--force"]) == 0, capsys.readouterr().err
    assert f"replaced {out}" in capsys.readouterr().out
    assert victim


def test_run_refuses_to_replace_a_sweep_that_is_computing(tmp_path, capsys):
    inputs = _user_tree(tmp_path)
    out = tmp_path / "sw"
    assert main(["sweep", str(inputs / "sweep.toml"), "--out", str(out)]) == 0
    fd = hold(out)                                   # as a running `ddmr sweep --resume` holds it
    try:
        before = snapshot(tmp_path)
        capsys.readouterr()
        assert main(["run", str(TEMPLATE), "--out", str(out), "--force", *QUICK]) == 2
        assert "another ddmr command is writing it now" in capsys.readouterr().err
        assert main(["sweep", "--resume", str(out)]) == 2
        assert "another ddmr command is writing in it now" in capsys.readouterr().err
        assert snapshot(tmp_path) == before
    finally:
        os.close(fd)


def test_resume_never_writes_through_a_linked_chunks_directory(tmp_path, capsys):
    inputs = _user_tree(tmp_path)
    out = tmp_path / "sw"
    assert main(["sweep", str(inputs / "sweep.toml"), "--out", str(out)]) == 0
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "mine.npz").write_bytes(b"precious")
    shutil.rmtree(out / "chunks")
    (out / "chunks").symlink_to(elsewhere)
    capsys.readouterr()
    assert main(["sweep", "--resume", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "chunks/ is not the directory ddmr made" in err
    assert [p.name for p in elsewhere.iterdir()] == ["mine.npz"] and (elsewhere / "mine.npz").read_bytes() == b"precious"


def test_an_empty_out_is_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    for args in (["run", str(TEMPLATE), "--out", ""], ["analyze", str(TEMPLATE), "--figures", ""],
                 ["sweep", "x.toml", "--out", ""], ["report", "x", "--out", ""]):
        assert main(args) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "an empty path" in err, (args, err)
    assert list(tmp_path.iterdir()) == []
