"""A corpus of malformed scenario files: each must fail with one clear line per problem.

Every ``corpus/NN_name.toml`` starts with ``# expect: SUBSTRING``; further leading
``# expect:`` lines add more substrings. Each substring must appear in one of the problem
lines the loader reports (a file with several problems names them all).
Helper CSV files for the waypoint cases live in ``corpus/data/``.
"""

from pathlib import Path

import pytest

from ddmr.cli import main
from ddmr.scenario import Scenario, ScenarioError, load_scenario, validate_data

CORPUS = Path(__file__).resolve().parent / "corpus"
CASES = sorted(CORPUS.glob("*.toml"))
PREFIX = "ddmr: error: "


def expectations(path: Path) -> list[str]:
    lines = path.read_bytes().splitlines()
    assert lines and lines[0].startswith(b"# expect: "), f"{path.name}: first line must be '# expect: ...'"
    out = []
    for line in lines:
        if not line.startswith(b"#"):
            break
        if line.startswith(b"# expect: "):
            out.append(line[len(b"# expect: "):].decode("utf-8"))
    return out


def problems_of(path) -> list[str]:
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    return info.value.problems


def test_corpus_is_big_enough_and_well_formed():
    assert len(CASES) >= 35
    for path in CASES:
        assert path.name[:2].isdigit() and path.name[2] == "_", path.name
        assert expectations(path)
    assert len({p.name[:2] for p in CASES}) == len(CASES), "corpus numbers must be unique"


@pytest.mark.parametrize("path", CASES, ids=[p.stem for p in CASES])
def test_malformed_file_gives_one_line_per_problem(path):
    problems = problems_of(path)
    assert problems, "a ScenarioError must name at least one problem"
    for line in problems:
        assert line.startswith(f"{path}: "), line
        assert "\n" not in line and "\r" not in line, repr(line)
        assert line[len(f"{path}: "):].strip(), "empty problem text"
        assert "Traceback" not in line
    for want in expectations(path):
        assert any(want in line for line in problems), f"{want!r} not in:\n" + "\n".join(problems)


def test_several_problems_are_all_reported():
    path = CORPUS / "57_several_problems.toml"
    problems = problems_of(path)
    wanted = expectations(path)
    assert len(wanted) >= 3
    assert len(problems) == len(wanted) == 5, "\n".join(problems)
    # each expectation is met by its own line (not all by one long line)
    hits = [next(i for i, line in enumerate(problems) if w in line) for w in wanted]
    assert len(set(hits)) == len(wanted)


def test_waypoint_file_is_resolved_relative_to_the_scenario_file(tmp_path, monkeypatch):
    # the positive control for corpus 19-22: the same relative name is found next to the
    # scenario file whatever the working directory is.
    sub = tmp_path / "scenarios"
    sub.mkdir()
    (sub / "path.csv").write_text("x,y\n0,0\n1.5,1\n3,0\n")
    (sub / "s.toml").write_text('[trajectory]\nkind = "waypoints"\nfile = "path.csv"\n')
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    s = load_scenario(sub / "s.toml")
    assert s.trajectory.points_m == [(0.0, 0.0), (1.5, 1.0), (3.0, 0.0)]
    # and the corpus's relative names are not looked up in the working directory
    (elsewhere / "data").mkdir()
    (elsewhere / "data" / "no_such_file.csv").write_text("x,y\n0,0\n1,1\n")
    with pytest.raises(ScenarioError, match="no such waypoint file"):
        load_scenario(CORPUS / "19_missing_waypoint_file.toml")


# ---------------------------------------------------------------- empty and valid files

def test_empty_file_is_the_all_defaults_scenario(tmp_path, capsys):
    # Decided from the code: every field of Scenario has a default (the trajectory's is
    # sine_then_line, the mode "sampled"), and the sampled-period check passes with the
    # default filters (T = 1 ms <= tau_d = 5 ms). So an empty file is a valid scenario.
    empty = tmp_path / "empty.toml"
    empty.write_text("")
    comments = tmp_path / "comments.toml"
    comments.write_text("# nothing but a comment\n\n   \n")
    assert load_scenario(empty) == Scenario() == load_scenario(comments)
    assert load_scenario(empty).simulation.mode == "sampled"
    assert main(["validate", str(empty), str(comments)]) == 0
    assert capsys.readouterr().out.splitlines() == [f"{empty}: ok", f"{comments}: ok"]


def test_validate_data_rejects_a_non_table():
    for data in ([], 5, "robot", None):
        with pytest.raises(ScenarioError) as info:
            validate_data(data, source="S")
        assert info.value.problems[0].startswith("S: a scenario must be a table")


# ---------------------------------------------------------------- the command line

FEW = ["01_string_for_number", "13_misspelt_gain", "29_unterminated_string",
       "40_mismatch_makes_parameter_invalid", "58_not_utf8"]


@pytest.mark.parametrize("stem", FEW)
def test_cli_validate_one_bad_file(stem, tmp_path, ddmr_cli):
    path = CORPUS / f"{stem}.toml"
    res = ddmr_cli("validate", path, cwd=tmp_path)
    assert res.returncode == 2, res
    assert "Traceback" not in res.stderr
    lines = res.stderr.splitlines()
    assert lines and all(line.startswith(f"{PREFIX}{path}: ") for line in lines), res.stderr
    assert [line[len(PREFIX):] for line in lines] == problems_of(path)
    assert res.stdout == ""


def test_cli_validate_all_files_in_one_call(tmp_path, ddmr_cli, template):
    # the valid template in the middle: reported ok, and the exit status is still 2
    files = CASES[:20] + [template] + CASES[20:]
    res = ddmr_cli("validate", *files, cwd=tmp_path)
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    lines = res.stderr.splitlines()
    assert all(line.startswith(PREFIX) for line in lines), res.stderr
    for path in CASES:
        mine = [line for line in lines if line.startswith(f"{PREFIX}{path}: ")]
        assert mine, f"{path.name} not reported"
        assert len(mine) == len(problems_of(path))
        for want in expectations(path):
            assert any(want in line for line in mine), (path.name, want)
    assert res.stdout.splitlines() == [f"{template}: ok"]
    assert len(lines) == sum(len(problems_of(p)) for p in CASES)


@pytest.mark.parametrize("args", [
    ["{corpus}/13_misspelt_gain.toml"],
    ["{corpus}/42_sample_period_above_filter_constant.toml"],   # found while building
    ["{corpus}/21_waypoint_csv_non_numeric_cell.toml"],
    ["{template}", "--set", "controller.pid.kp=-1"],            # an override makes it invalid
    ["{template}", "--set", "controller.pid"],                   # a malformed override
], ids=["unknown-key", "build-check", "waypoint-csv", "bad-override-value", "bad-override-syntax"])
def test_cli_run_bad_scenario_exits_2_and_writes_nothing(args, tmp_path, ddmr_cli, template):
    args = [a.format(corpus=CORPUS, template=template) for a in args]
    out = tmp_path / "results"
    res = ddmr_cli("run", *args, "--out", out, cwd=tmp_path)
    assert res.returncode == 2, res
    assert "Traceback" not in res.stderr
    lines = res.stderr.splitlines()
    assert lines and all(line.startswith(PREFIX) for line in lines), res.stderr
    assert res.stdout == ""
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == [], "nothing may be left behind"


def test_cli_validate_missing_file_and_directory(tmp_path, ddmr_cli):
    res = ddmr_cli("validate", tmp_path / "nope.toml", tmp_path, cwd=tmp_path)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert res.stderr.splitlines() == [f"{PREFIX}{tmp_path / 'nope.toml'}: no such file",
                                       f"{PREFIX}{tmp_path}: is a directory, not a scenario file"]


# ---------------------------------------------------------------- regressions (bugs found and fixed)

@pytest.mark.parametrize("text, bogus", [
    ('[output]\nfigures = ["path", "map"]\n', "output.figures.bool"),
    ('[output]\nfigures = 3\n', "output.figures.bool"),
    ('[output]\nsignals = "x"\n', "output.signals.literal"),
], ids=["figures-list", "figures-int", "signals-str"])
def test_union_branch_tags_do_not_leak_into_key_paths(tmp_path, text, bogus):
    path = tmp_path / "s.toml"
    path.write_text(text)
    problems = problems_of(path)
    assert not any(bogus in line for line in problems), problems
    assert len(problems) == 1, problems


@pytest.mark.parametrize("text", [
    '[controller.pid]\n"kp\\np" = 1\n',
    '["robot\\nx"]\na = 1\n',
    '[trajectory]\nkind = "waypoints"\nfile = "a\\nb.csv"\n',
], ids=["key", "section", "waypoint-file"])
def test_problem_stays_one_line_when_a_key_contains_a_newline(tmp_path, text):
    path = tmp_path / "s.toml"
    path.write_text(text)
    for line in problems_of(path):
        assert "\n" not in line, repr(line)


@pytest.mark.parametrize("name", ["plain.csv/x.csv", "a" * 300 + ".csv"], ids=["through-a-file", "too-long"])
def test_unreadable_waypoint_file_is_a_scenario_error(tmp_path, name):
    (tmp_path / "plain.csv").write_text("x,y\n0,0\n1,1\n")
    path = tmp_path / "s.toml"
    path.write_text(f'[trajectory]\nkind = "waypoints"\nfile = "{name}"\n')
    with pytest.raises(ScenarioError, match="trajectory.file"):
        load_scenario(path)


@pytest.mark.parametrize("name", ["plain.txt/s.toml", "a" * 300 + ".toml"], ids=["through-a-file", "too-long"])
def test_unreadable_scenario_path_is_a_scenario_error(tmp_path, ddmr_cli, name):
    (tmp_path / "plain.txt").write_text("x")
    res = ddmr_cli("validate", tmp_path / name, cwd=tmp_path)
    assert "Traceback" not in res.stderr, res.stderr
    assert res.returncode == 2
    assert res.stderr.startswith(f"{PREFIX}{tmp_path / name}: ")


@pytest.mark.parametrize("gains", [
    {"kp": 5e-324}, {"kd": 5e-324}, {"kp": 1e-20, "ki": 1e308},
    {"angular": {"kp": 5e-324}},
], ids=["kp-subnormal", "kd-subnormal", "kp-tiny-ki-huge", "angular-kp-subnormal"])
def test_tiny_pid_gain_is_valid_or_a_scenario_error(gains):
    try:
        validate_data({"controller": {"pid": gains}}, source="S")
    except ScenarioError:
        pass


@pytest.mark.parametrize("text, hidden", [
    ('[robot]\nchassis_mass_kg = -1\n[simulation]\nmode = "sampled"\ncontrol_period_s = 0.01\n',
     "simulation.control_period_s"),
    ('[robot]\nchassis_mass_kg = -1\n[disturbances.encoder]\ncounts_per_rev = 10\n'
     '[simulation]\nmode = "continuous"\n', "disturbances.encoder"),
], ids=["build-level", "cross-key"])
def test_field_errors_do_not_hide_other_problems(tmp_path, text, hidden):
    path = tmp_path / "s.toml"
    path.write_text(text)
    problems = problems_of(path)
    assert any("robot.chassis_mass_kg" in line for line in problems)
    assert any(hidden in line for line in problems), problems


# ---------------------------------------------------------------- limits on input files

def test_a_file_larger_than_the_limit_is_one_line_before_it_is_read(tmp_path, monkeypatch):
    from ddmr.scenario import load
    monkeypatch.setattr(load, "MAX_INPUT_BYTES", 1000)
    big = tmp_path / "big.toml"
    big.write_text("# padding\n" * 200)
    with pytest.raises(ScenarioError) as info:
        load_scenario(big)
    assert info.value.problems == [f"{big}: 2,000 bytes is larger than the limit for an input file (1,000 bytes)"]


def test_nesting_at_the_limit_is_read_and_beyond_it_refused(tmp_path):
    from ddmr.scenario.load import MAX_NESTING, nesting_depth, read_toml
    ok, deep = tmp_path / "ok.toml", tmp_path / "deep.toml"
    # the document itself is the first level, each array one more
    ok.write_text("x = " + "[" * (MAX_NESTING - 1) + "]" * (MAX_NESTING - 1) + "\n")
    deep.write_text("x = " + "[" * MAX_NESTING + "]" * MAX_NESTING + "\n")
    assert nesting_depth(read_toml(ok)) == MAX_NESTING
    with pytest.raises(ScenarioError, match=f"nested more than {MAX_NESTING} levels deep"):
        read_toml(deep)


def test_a_utf8_byte_order_mark_is_accepted(tmp_path, template):
    plain = template.read_text()
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + plain.encode("utf-8"))
    assert load_scenario(bom) == load_scenario(template)
    csv = tmp_path / "path.csv"
    csv.write_bytes(b"\xef\xbb\xbfx,y\n0,0\n1,1\n")
    (tmp_path / "wp.toml").write_text('[trajectory]\nkind = "waypoints"\nfile = "path.csv"\n')
    assert load_scenario(tmp_path / "wp.toml").trajectory.points_m == [(0.0, 0.0), (1.0, 1.0)]
