"""A corpus of malformed sweep files: each is refused, by `ddmr validate` and by `ddmr sweep`,
with one line per problem, exit 2, and nothing created.

Every ``corpus/NN_name.toml`` starts with ``# expect: SUBSTRING``; further leading
``# expect:`` lines add more substrings, each of which must appear in the problem lines.
Base scenarios the cases point at live in ``corpus/data/``.
"""

import os
from pathlib import Path

import pytest

from ddmr.cli import main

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


def snapshot(root: Path) -> dict:
    return {str(p.relative_to(root)): p.read_bytes() if p.is_file() else None for p in sorted(root.rglob("*"))}


def _check(err: str, path: Path) -> list[str]:
    assert "Traceback" not in err, err
    lines = err.splitlines()
    assert lines, "a refusal names at least one problem"
    for line in lines:
        assert line.startswith(PREFIX), line
        assert line[len(PREFIX):].strip()
    for want in expectations(path):
        assert any(want in line for line in lines), f"{want!r} not in:\n{err}"
    return lines


def test_corpus_is_big_enough_and_well_formed():
    assert len(CASES) >= 40
    for path in CASES:
        assert path.name[:2].isdigit() and path.name[2] == "_", path.name
        assert expectations(path)
    assert len({p.name[:2] for p in CASES}) == len(CASES), "corpus numbers must be unique"


@pytest.fixture
def elsewhere(tmp_path, monkeypatch):
    """An empty working directory (relative paths in the cases are not looked up there)."""
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.mark.parametrize("path", CASES, ids=[p.stem for p in CASES])
def test_validate_and_sweep_refuse_with_the_same_lines_and_create_nothing(path, elsewhere, capsys):
    before = snapshot(CORPUS)
    assert main(["validate", str(path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    validated = _check(captured.err, path)
    out = elsewhere / "results"
    assert main(["sweep", str(path), "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert _check(captured.err, path) == validated
    assert "runs simulated" not in captured.out
    assert list(elsewhere.iterdir()) == [], "nothing may be left behind"
    assert snapshot(CORPUS) == before


def test_several_problems_are_all_reported(capsys):
    path = CORPUS / "37_several_problems.toml"
    assert main(["validate", str(path)]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == len(expectations(path)) == 3
    assert [next(i for i, line in enumerate(lines) if w in line) for w in expectations(path)] == [0, 1, 2]


def test_a_valid_sweep_validates_with_its_estimate(tmp_path, capsys):
    (tmp_path / "s.toml").write_text(f'scenario = "{CORPUS / "data" / "base.toml"}"\nruns = 3\n[parameters]\n'
                                     '"disturbances.payload[0].mass_kg" = { dist = "uniform", low = 0.0, high = 2.0 }\n'
                                     '"simulation.initial_pose[2]" = { dist = "grid", values = [0.0, 0.3] }\n')
    assert main(["validate", str(tmp_path / "s.toml")]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"{tmp_path / 's.toml'}: ok (a sweep: 12 runs (6 draws x 2 controllers), about ")
    assert "of memory and" in out and "on disk)" in out


def test_validate_tells_sweeps_and_scenarios_apart(tmp_path, capsys):
    # a scenario with a misspelt top-level key stays a scenario; `parameters` alone makes a sweep
    (tmp_path / "scenario.toml").write_text("seed = 3\n")
    (tmp_path / "sweep.toml").write_text("[parameters]\n")
    assert main(["validate", str(tmp_path / "scenario.toml"), str(tmp_path / "sweep.toml")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == [f"{PREFIX}{tmp_path / 'scenario.toml'}: seed: unknown key (check its spelling; "
                   "`ddmr schema` lists every key)",
                   f"{PREFIX}{tmp_path / 'sweep.toml'}: scenario: required key missing"]


def test_the_readme_sweep_is_a_valid_sweep(tmp_path, capsys):
    import re
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    block = re.findall(r"```toml\n(.*?)```", readme, re.S)[1]
    assert 'scenario = "base.toml"' in block
    (tmp_path / "base.toml").write_text("[[disturbances.payload]]\nmass_kg = 1.0\ntime_s = 5.0\n")
    (tmp_path / "s.toml").write_text(block)
    assert main(["validate", str(tmp_path / "s.toml")]) == 0, capsys.readouterr().err
    assert sorted(os.listdir(tmp_path)) == ["base.toml", "s.toml"]


def test_draws_checked_in_worker_processes_give_the_same_lines(monkeypatch, capsys):
    import ddmr.sweep.run as run
    path = CORPUS / "25_invalid_draws.toml"
    assert main(["validate", str(path)]) == 2
    alone = capsys.readouterr().err
    monkeypatch.setattr(run, "PARALLEL_CHECKS", 5)       # 80 checks: two worker processes
    monkeypatch.setattr(run, "_CHECK_BLOCK", 7)
    monkeypatch.setattr(run.os, "cpu_count", lambda: 2)
    import concurrent.futures
    pools = []
    real = concurrent.futures.ProcessPoolExecutor

    def pool(workers, **kw):
        pools.append(workers)
        return real(workers, **kw)

    monkeypatch.setattr(concurrent.futures, "ProcessPoolExecutor", pool)
    assert main(["validate", str(path)]) == 2
    assert capsys.readouterr().err == alone
    assert pools == [2]
