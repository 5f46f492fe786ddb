"""``ddmr plant`` on the corpus of inputs files (corpus_plant/, expectations in EXPECT.toml),
and its limits: file size, integrator steps, outputs that cannot be written."""

import csv
import os
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest

from ddmr.analysis import plant_io
from ddmr.cli import build_parser, main
from ddmr.model.plant import Plant
from ddmr.sim.engine import replay

CORPUS = Path(__file__).parent / "corpus_plant"
EXPECT = tomllib.loads((CORPUS / "EXPECT.toml").read_text(encoding="utf-8"))
ERRORS = [(name, [], text) for name, text in EXPECT["errors"].items()] + [
    (name, case["args"], case["expect"]) for name, case in EXPECT["errors_with_args"].items()]


def _plant(tmp_path, capsys, name, *args, out="out.csv"):
    """Run ``ddmr plant`` on a copy of corpus file ``name`` in ``tmp_path``: (status, stdout, stderr)."""
    src = tmp_path / name
    if not src.exists():
        shutil.copyfile(CORPUS / name, src)
    rc = main(["plant", "--inputs", str(src), "--out", str(tmp_path / out), *args])
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def test_the_corpus_is_complete():
    listed = set(EXPECT["errors"]) | set(EXPECT["errors_with_args"]) | set(EXPECT["same_output"]) \
        | set(EXPECT["same_output"].values()) | set(EXPECT["same_states"]) | set(EXPECT["clipped"]) \
        | {c["same_as"] for c in EXPECT["clipped"].values()}
    assert listed == {p.name for p in CORPUS.glob("*.csv")}


@pytest.mark.parametrize("name, args, message", ERRORS, ids=[e[0] for e in ERRORS])
def test_malformed_inputs_one_line_exit_2_no_output(tmp_path, capsys, name, args, message):
    rc, out, err = _plant(tmp_path, capsys, name, *args)
    assert rc == 2, err
    assert err.count("\n") == 1 and err.startswith("ddmr: error: ") and str(tmp_path / name) in err, err
    assert message in err, err
    assert out == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]      # no output, no partial file


@pytest.mark.parametrize("name, ref", EXPECT["same_output"].items())
def test_accepted_variants_give_the_reference_output_byte_for_byte(tmp_path, capsys, name, ref):
    rc, out, err = _plant(tmp_path, capsys, ref, out="ref.csv")
    assert rc == 0 and err == "", err
    rc, out, err = _plant(tmp_path, capsys, name)
    assert rc == 0 and err == "", err
    assert f"wrote {tmp_path / 'out.csv'} (4 rows)" in out
    assert (tmp_path / "out.csv").read_bytes() == (tmp_path / "ref.csv").read_bytes()


def _table(path):
    with open(path) as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


@pytest.mark.parametrize("name, ref", EXPECT["same_states"].items())
def test_t_need_not_start_at_0(tmp_path, capsys, name, ref):
    # the help: "the robot starts at rest at (0, 0, 0) at the first row's time"
    assert _plant(tmp_path, capsys, ref, out="ref.csv")[0] == 0
    assert _plant(tmp_path, capsys, name)[0] == 0
    header, got = _table(tmp_path / "out.csv")
    _, want = _table(tmp_path / "ref.csv")
    _, inputs = _table(tmp_path / name)
    assert header == ["t", "x", "y", "theta", "v", "omega", "i_R", "i_L"]
    assert np.array_equal(got[:, 0], inputs[:, 0])                 # the file's own clock
    assert np.all(got[0, 1:] == 0.0)                               # at rest at the first row
    assert np.abs(want[-1, 1:]).max() > 0.1                        # the reference did move
    np.testing.assert_allclose(got[:, 1:], want[:, 1:], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("name, case", EXPECT["clipped"].items())
def test_inputs_beyond_the_supply_are_clipped_with_a_warning(tmp_path, capsys, name, case):
    assert _plant(tmp_path, capsys, case["same_as"], out="ref.csv")[0] == 0
    rc, out, err = _plant(tmp_path, capsys, name)
    assert rc == 0
    assert err.count("\n") == 1 and case["warning"].replace(name, str(tmp_path / name)) in err, err
    assert (tmp_path / "out.csv").read_bytes() == (tmp_path / "ref.csv").read_bytes()


def test_help_states_the_limits():
    text = build_parser()._subparsers._group_actions[0].choices["plant"].format_help()
    text = " ".join(text.split())
    assert "64 MiB of inputs" in text and "2e8 integrator steps of 0.25 ms" in text
    assert "at the first row's time (t need not start at 0" in text
    # what the help says is what the code does
    assert plant_io.MAX_INPUT_BYTES == 64 * 2**20
    assert replay.__kwdefaults__["max_steps"] == 2e8 and replay.__kwdefaults__["max_step_s"] == 2.5e-4


def test_replay_refuses_too_many_steps_before_any_work():
    with pytest.raises(ValueError, match=r"the inputs span 1e\+06 s \(t = 0 to 1e\+06\): 4e\+09 integrator steps "
                                         r"of 0.25 ms, more than the limit of 2e\+08"):
        replay(Plant(), [0.0, 1e6], [[6.0, 6.0], [0.0, 0.0]])
    # the count is the kernel's: 4000 steps of 0.25 ms in 1 s (one more where a payload lands)
    replay(Plant(), [0.0, 1.0], [[6.0, 6.0], [0.0, 0.0]], max_steps=4000)
    with pytest.raises(ValueError, match="4e\\+03 integrator steps"):
        replay(Plant(), [0.0, 1.0], [[6.0, 6.0], [0.0, 0.0]], max_steps=3999)


def test_a_very_short_interval_still_gets_a_step():
    # 2e-13 s: (2e-13 / 2.5e-4) - 1e-9 rounds up to 0 steps; the input must still act
    x = replay(Plant(), [0.0, 2e-13], [[6.0, 6.0], [0.0, 0.0]])
    assert x[-1, 5] > 0.0                        # i_R = u t / L_a after a moment


def test_a_file_larger_than_the_limit_is_refused_unread(tmp_path, capsys):
    big = tmp_path / "big.csv"
    with open(big, "wb") as fh:                  # sparse: costs no disk
        fh.write(b"t,u_R,u_L\n0,6,6\n")
        fh.truncate(plant_io.MAX_INPUT_BYTES + 1)
    rc = main(["plant", "--inputs", str(big), "--out", str(tmp_path / "out.csv")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1
    assert f"--inputs {big}: 67,108,865 bytes, more than the limit of 67,108,864 bytes" in err
    assert not (tmp_path / "out.csv").exists()


@pytest.mark.parametrize("inputs, out, message", [
    ("DIR", "out.csv", "--inputs DIR: is a directory, not a CSV file"),
    ("in.csv", "in.csv", "--out in.csv: is also the input in.csv; write to another file"),
    ("in.csv", "DIR", "--out DIR: is a directory; give a file name"),
    ("in.csv", "afile.txt/out.csv", "--out afile.txt/out.csv: "),
    ("missing.csv", "out.csv", "--inputs: no such file: missing.csv"),
])
def test_paths_that_cannot_be_used(tmp_path, capsys, monkeypatch, inputs, out, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "DIR").mkdir()
    (tmp_path / "afile.txt").write_text("x")
    shutil.copyfile(CORPUS / "s00_plain.csv", tmp_path / "in.csv")
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["plant", "--inputs", inputs, "--out", out]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    assert (tmp_path / "in.csv").read_bytes() == (CORPUS / "s00_plain.csv").read_bytes()
    assert (tmp_path / "afile.txt").read_text() == "x"


def test_out_in_a_file_names_the_file(tmp_path, capsys):
    (tmp_path / "afile.txt").write_text("x")
    shutil.copyfile(CORPUS / "s00_plain.csv", tmp_path / "in.csv")
    assert main(["plant", "--inputs", str(tmp_path / "in.csv"), "--out", str(tmp_path / "afile.txt" / "sub.csv")]) == 2
    assert f"{tmp_path / 'afile.txt'} is a file, not a directory" in capsys.readouterr().err


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write in a read-only directory")
def test_read_only_directory(tmp_path, capsys):
    shutil.copyfile(CORPUS / "s00_plain.csv", tmp_path / "in.csv")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        assert main(["plant", "--inputs", str(tmp_path / "in.csv"), "--out", str(ro / "out.csv")]) == 2
    finally:
        ro.chmod(0o755)
    assert "permission denied" in capsys.readouterr().err and not any(ro.iterdir())


def test_unwritable_directory_is_refused_before_reading_the_inputs(tmp_path, capsys, monkeypatch):
    # as a read-only directory looks to a user who is not root (the tests may run as root)
    real = os.access
    monkeypatch.setattr(os, "access",
                        lambda p, mode, **kw: False if Path(p) == tmp_path / "ro" else real(p, mode, **kw))
    (tmp_path / "ro").mkdir()
    # a missing inputs file: had the inputs been read first, the error would name them
    assert main(["plant", "--inputs", str(tmp_path / "nope.csv"), "--out", str(tmp_path / "ro" / "out.csv")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"cannot write in {tmp_path / 'ro'}: permission denied" in err
