"""How a sweep runs: draws made once (bit for bit the per-key generators they always were),
chunks a pure function of their arguments, runs grouped by what a batch must share, the
tables streamed and the figures' memory bounded, the estimate against a real sweep."""

import dataclasses
import itertools
import json
import shutil
import tomllib
import zlib

import numpy as np
import pytest

from ddmr.analysis import sweep_report
from ddmr.cli import main
from ddmr.scenario import build, validate_data
from ddmr.sim.batch import METRIC_KEYS, simulate_batch
from ddmr.sweep import Sweep, draw, draw_columns
from ddmr.sweep.budget import estimate
from ddmr.sweep.run import resolve_base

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


def _reference_draw(sweep):
    """The draws as ddmr made them before they were arrays (one list per key, all at once)."""
    grids = {k: d.values for k, d in sweep.parameters.items() if d.dist == "grid"}
    points = list(itertools.product(*grids.values())) or [()]
    n = len(points) * sweep.runs
    out = {}
    for key, d in sweep.parameters.items():
        rng = np.random.default_rng([sweep.seed, zlib.crc32(key.encode())])
        if d.dist == "grid":
            j = list(grids).index(key)
            out[key] = [p[j] for p in points for _ in range(sweep.runs)]
        elif d.dist == "fixed":
            out[key] = [d.value] * n
        elif d.dist == "uniform":
            out[key] = rng.uniform(d.low, d.high, n).tolist()
        elif d.dist == "normal":
            x = rng.normal(d.mean, d.std, n)
            out[key] = np.clip(x, d.min if d.min is not None else -np.inf,
                               d.max if d.max is not None else np.inf).tolist()
        elif d.dist == "choice":
            out[key] = [d.values[i] for i in rng.integers(0, len(d.values), n)]
        else:
            out[key] = rng.integers(0, 2**32, n, dtype=np.int64).tolist()
    return out


def test_draws_are_bit_for_bit_those_of_the_per_key_generators():
    s = Sweep.model_validate({"scenario": "b.toml", "runs": 7, "seed": 99, "parameters": {
        "a": {"dist": "grid", "values": [1, 2, 3]}, "u": {"dist": "uniform", "low": -1.0, "high": 3.0},
        "b": {"dist": "grid", "values": ["x", "y"]}, "n": {"dist": "normal", "mean": 1.0, "std": 2.0, "min": 0.5},
        "c": {"dist": "choice", "values": [0.1, "s", [1, 2]]}, "f": {"dist": "fixed", "value": {"k": 1}},
        "s": {"dist": "seed"}}})
    got, want = draw(s), _reference_draw(s)
    assert list(got) == list(want)
    for key in want:
        assert got[key] == want[key] and [type(v) for v in got[key]] == [type(v) for v in want[key]], key
    cols = draw_columns(s)
    assert cols["u"].data.dtype == np.float64 and cols["s"].data.dtype == np.int64
    assert cols["c"].values == (0.1, "s", [1, 2]) and cols["f"].data.strides == (0,)    # fixed: no memory
    assert cols["u"].take(10, 13) == want["u"][10:13] and cols["a"].take(20, 42) == want["a"][20:42]


SWEEP = """scenario = "base.toml"
runs = 3
seed = 11
[parameters]
"disturbances.payload[0].mass_kg" = { dist = "uniform", low = 0.0, high = 2.0 }
"simulation.initial_pose[2]" = { dist = "grid", values = [0.0, 0.3] }
"""


def _counting(monkeypatch, calls):
    import ddmr.sweep.spec as spec
    real = spec.draw_columns

    def counted(sweep):
        calls.append(sweep.draws)
        return real(sweep)

    monkeypatch.setattr(spec, "draw_columns", counted)
    monkeypatch.setattr(sweep_report.store, "draw_columns", counted)


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """A finished sweep of 6 draws x 2 controllers in chunks of 4, and the draws it made."""
    root = tmp_path_factory.mktemp("engine")
    (root / "base.toml").write_text(BASE)
    (root / "sweep.toml").write_text(SWEEP)
    calls = []
    with pytest.MonkeyPatch.context() as mp:
        _counting(mp, calls)
        assert main(["sweep", str(root / "sweep.toml"), "--out", str(root / "o"), "--chunk-size", "4"]) == 0
    return root / "o", calls


@pytest.fixture
def opened(swept):
    state = sweep_report.open_sweep(swept[0])
    yield state
    state.close()


def test_draws_are_made_once_and_tables_streamed_in_blocks(swept, tmp_path, monkeypatch, capsys):
    done, calls = swept
    assert calls == [6]                                  # checked, simulated, assembled: one draw
    d = tmp_path / "d"
    shutil.copytree(done, d)
    for chunk in sorted((d / "chunks").iterdir())[::2]:
        chunk.unlink()
    (d / "runs.csv").unlink()
    calls = []
    _counting(monkeypatch, calls)
    monkeypatch.setattr(sweep_report.summary, "_CSV_BLOCK", 4)   # blocks that straddle the chunks
    assert main(["sweep", "--resume", str(d)]) == 0
    assert calls == [6]
    whole = (done / "runs.csv").read_bytes()
    assert (d / "runs.csv").read_bytes() == whole
    import pyarrow.parquet as pq
    table = pq.read_table(d / "runs.parquet")
    assert table.num_rows == 12 and table.column("run").to_pylist() == list(range(6)) * 2
    lines = [line.split(",") for line in whole.decode().splitlines()]
    assert table.column("e_y_rms").to_pylist()[7] == float(lines[8][lines[0].index("e_y_rms")])


def test_a_chunk_is_a_pure_function_of_its_arguments(opened):
    resolved = json.loads(json.dumps(opened.resolved))          # a copy, as a Dask worker receives it
    for loop, start, stop in opened.chunks():
        values = {k: c.take(start, stop) for k, c in opened.columns.items()}
        res = sweep_report.compute_chunk(resolved, loop, start, stop, values)
        stored = next(p for p in (opened.directory / "chunks").iterdir() if p.name.startswith(f"{loop}_{start:010d}"))
        with np.load(stored) as z:
            for k in (*METRIC_KEYS, "ok", "position_error_trace", "trace_t_s"):
                np.testing.assert_array_equal(res[k], z[k], err_msg=k)


def test_the_envelope_reads_an_evenly_spaced_subset(opened, monkeypatch):
    assert sweep_report.subset(5, 10).tolist() == [0, 1, 2, 3, 4]
    assert sweep_report.subset(101, 5).tolist() == [0, 25, 50, 75, 100]
    pick = sweep_report.subset(opened.n, 3)
    tr, t = sweep_report._traces(sweep_report._chunk_files(opened, "smc"), pick, opened.shown)
    assert tr.shape == (3, t.shape[0]) and t.shape[0] == 21       # 1 s every 50 ms
    full = sweep_report.compute_chunk(opened.resolved, "smc", 0, opened.n,
                                      {k: c.take(0, opened.n) for k, c in opened.columns.items()})
    np.testing.assert_array_equal(tr, full["position_error_trace"][pick])
    assert sweep_report.envelope_runs(opened.n, opened) == 6
    monkeypatch.setattr(sweep_report.assembly, "ENVELOPE_RUNS", 3)
    assert sweep_report.envelope_runs(opened.n, opened) == 3
    monkeypatch.setattr(sweep_report.assembly, "ENVELOPE_VALUES", 21 * 2)  # long traces: fewer runs
    assert sweep_report.envelope_runs(opened.n, opened) == 2


def test_the_estimate_bounds_what_a_sweep_writes(opened):
    est = estimate(opened.sweep, resolve_base(tomllib.loads(BASE)), chunk_size=4)
    assert (est.points, est.draws, est.runs, est.trace_samples) == (2, 6, 12, 21)
    d = opened.directory
    chunks = sum(p.stat().st_size for p in (d / "chunks").iterdir())
    csv = (d / "runs.csv").stat().st_size
    assert chunks <= est.disk["chunks"] <= 3 * chunks
    assert csv <= est.disk["runs.csv"] <= 3 * csv
    assert (d / "runs.parquet").stat().st_size <= est.disk["runs.parquet"] + 20_000


GROUPED = """scenario = "base.toml"
runs = 2
seed = 4
[parameters]
"simulation.duration_s" = { dist = "grid", values = [1.0, 1.5] }
"simulation.mode" = { dist = "choice", values = ["sampled", "continuous"] }
"trajectory.amplitude_m" = { dist = "choice", values = [0.5, 1.0] }
"simulation.substeps" = { dist = "choice", values = [3, 4] }
"""


def test_runs_that_cannot_share_a_batch_are_grouped(tmp_path, capsys):
    # timing, mode and trajectory all drawn: every chunk mixes runs that no one batch can hold
    (tmp_path / "base.toml").write_text(BASE)
    (tmp_path / "g.toml").write_text(GROUPED)
    out = tmp_path / "g"
    assert main(["sweep", str(tmp_path / "g.toml"), "--out", str(out), "--chunk-size", "3"]) == 0, \
        capsys.readouterr().err
    rows = [line.split(",") for line in (out / "runs.csv").read_text().splitlines()]
    assert len(rows) == 1 + 8
    # each run equals that run simulated alone, from its own scenario
    for row in rows[1:]:
        cells = dict(zip(rows[0], row))
        doc = validate_data(tomllib.loads(BASE)).model_dump(mode="json", exclude_none=True)
        doc["simulation"]["duration_s"] = float(cells["simulation.duration_s"])
        doc["simulation"]["mode"] = cells["simulation.mode"]
        doc["simulation"]["substeps"] = int(cells["simulation.substeps"])
        doc["trajectory"]["amplitude_m"] = float(cells["trajectory.amplitude_m"])
        doc["controller"]["velocity_loop"] = cells["controller"]
        alone = simulate_batch([build(validate_data(doc))])
        assert format(float(alone["e_y_rms"][0]), ".17g") == cells["e_y_rms"], cells


def test_a_waypoint_base_sweeps(tmp_path, capsys):
    (tmp_path / "path.csv").write_text("x,y\n0,0\n0.5,0.2\n1,0\n")
    (tmp_path / "base.toml").write_text('[trajectory]\nkind = "waypoints"\nfile = "path.csv"\n'
                                        '[simulation]\nduration_s = 1.0\n')
    (tmp_path / "s.toml").write_text('scenario = "base.toml"\nruns = 4\ncontrollers = ["pid"]\n[parameters]\n'
                                     '"trajectory.speed_m_s" = { dist = "choice", values = [0.4, 0.5] }\n')
    assert main(["sweep", str(tmp_path / "s.toml"), "--out", str(tmp_path / "o")]) == 0, capsys.readouterr().err
    assert "points_m" in (tmp_path / "o" / "base_scenario.toml").read_text()     # the base stands alone


@pytest.mark.parametrize("base, sweep", [(BASE, SWEEP), (BASE, GROUPED)], ids=["continuous-and-grid", "grouped"])
def test_the_runs_the_check_built_are_simulated_not_built_again(tmp_path, monkeypatch, capsys, base, sweep):
    """A new sweep simulates the very runs its check of the draws built (in this process or in
    worker processes); they are those a chunk builds from its arguments, and give the same
    files bit for bit as a sweep that builds every chunk again (a resumed one)."""
    import pickle

    import ddmr.sweep.run as run
    from ddmr.sweep.check import load_checked
    from ddmr.sweep.run import build_runs
    (tmp_path / "base.toml").write_text(base)
    (tmp_path / "s.toml").write_text(sweep)
    checked = load_checked(tmp_path / "s.toml", chunk_size=4)
    n = checked.sweep.draws
    values = {k: c.take(0, n) for k, c in checked.columns.items()}
    kept = checked.check_draws(keep=True)
    for loop in checked.sweep.controllers:
        rebuilt = build_runs(checked.resolved, loop, values, first=0, count=n)
        assert [key for key, _ in kept.take(loop, 0, n)] == [run.batch_key(s, spec) for s, spec in rebuilt]
        assert [pickle.dumps(spec) for _, spec in kept.take(loop, 0, n)] == [pickle.dumps(spec) for _, spec in rebuilt]

    def built_again(*a, **k):
        raise AssertionError("a chunk was built again")

    import concurrent.futures
    pools, futures = [], []

    class pool(concurrent.futures.ProcessPoolExecutor):
        def __init__(self, workers, **kw):
            pools.append(workers)
            super().__init__(workers, **kw)

        def submit(self, *a, **k):
            futures.append(super().submit(*a, **k))
            return futures[-1]

    files = {}
    for how in ("here", "workers", "rebuilt"):
        with monkeypatch.context() as mp:
            if how != "rebuilt":
                mp.setattr(sweep_report.simulate, "build_runs", built_again)
            if how == "workers":
                mp.setattr(run, "PARALLEL_CHECKS", 2)
                mp.setattr(run.os, "cpu_count", lambda: 2)
                mp.setattr(concurrent.futures, "ProcessPoolExecutor", pool)
            if how == "rebuilt":
                mp.setattr(run, "KEEP_BUILT_RUNS", 0)      # (nothing kept: each chunk builds its runs)
            out = tmp_path / how
            assert main(["sweep", str(tmp_path / "s.toml"), "--out", str(out), "--chunk-size", "3"]) == 0, \
                capsys.readouterr().err
        files[how] = {p.name: p.read_bytes() for p in sorted((out / "chunks").iterdir())}
        files[how]["runs.csv"] = (out / "runs.csv").read_bytes()
    assert pools == [2] and futures and all(f.exception() is None for f in futures)   # (checked in the workers)
    assert files["here"] == files["workers"] == files["rebuilt"]


def test_runs_built_from_another_base_are_not_used(tmp_path):
    from ddmr.sweep.check import load_checked
    (tmp_path / "base.toml").write_text(BASE)
    (tmp_path / "s.toml").write_text(SWEEP)
    checked = load_checked(tmp_path / "s.toml", chunk_size=4)
    kept = checked.check_draws(keep=True)
    changed = json.loads(json.dumps(kept.base))
    changed["simulation"]["duration_s"] = 1.5
    other = dataclasses.replace(kept, base=changed)
    for built, used in ((kept, True), (other, False)):
        state, _ = sweep_report.prepare(tmp_path / f"o{used}", checked.sweep, checked.resolved, chunk_size=4,
                                        check=lambda b=built: b, columns=checked.columns)
        assert (state.built is built) is used
        state.close()
