"""A user's own velocity loop, end to end, on exactly the shipped files of examples/extending/
(docs/extending.md): the CLI run tracks, every engine gives the same numbers, the sweep runs,
and the docs show the files as they are.

A user's loop is compiled once per version of its file and cached (ddmr.sim.kernels): on a
machine that has not run these files, the first test to simulate pays the compilation of
the single-run kernels, the batch test that of the batch engine's.
"""

import csv
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from ddmr.analysis.metrics import run_metrics
from ddmr.cli import main
from ddmr.scenario import build, load_scenario
from ddmr.sim.batch import METRIC_KEYS, MIN_LANE_RUNS, log_metrics, simulate_batch
from ddmr.sim.engine import LOG_LABELS

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "extending"
LOOP_FILE = EXAMPLE / "damped_pi.py"
SCENARIO = EXAMPLE / "scenario.toml"
SWEEP = EXAMPLE / "sweep.toml"
DOC = ROOT / "docs" / "extending.md"
LOOP = "damped_pi.py:DampedPI"

# metrics that are sums over the run: the batch engine adds them up as the run goes, in
# numba, run_metrics with numpy afterwards; they agree to rounding (tests/sim/test_batch.py)
_SUMS = re.compile(r".*_(iae|ise|itae|rms|rms_nm)$|^control_total_variation_v_per_s$")


# the loop registers itself in this process; the modules after this one see the registry,
# the loaded files and the compiled kernels as they were
pytestmark = pytest.mark.usefixtures("forget_user_loops")


@pytest.fixture(scope="module")
def single():
    """The example's scenario through the single-run engine: (spec, result, run_metrics)."""
    spec = build(load_scenario(SCENARIO))
    result = spec.simulate()
    return spec, result, run_metrics(result, spec.metrics)


def _batch_reduction(spec, result):
    """The batch engine's own metric reduction on the single-run engine's full log."""
    totals = result.meta["totals"]        # (the running peaks and squared integrals: only their last row is read)
    log = np.column_stack([result[name] if name in result.signals else np.full_like(result.t_s, totals.get(name, 0.0))
                           for name in LOG_LABELS])
    out = np.full(len(METRIC_KEYS), np.nan)
    landing = np.array([0, *result.meta["landing_steps"]], dtype=np.int64)
    log_metrics(log, log.shape[0], spec.sim_kwargs["control_period_s"], spec.plant.is_dc,
                spec.plant.input_limit, spec.metrics.late_after_s, spec.metrics.capture_radius_m, landing, out)
    return out


def _assert_same_as_single(got: dict, spec, result, metrics, what: str):
    """``got`` ({metric: value}) is the single run's: bit for bit against the batch's own
    reduction of the single run's log, and against run_metrics (bit for bit except the sums,
    which agree to rounding)."""
    want = _batch_reduction(spec, result)
    for j, key in enumerate(METRIC_KEYS):
        value = got[key]
        assert (math.isnan(value) and math.isnan(want[j])) or value == want[j], (what, key, value, want[j])
        if metrics.get(key) is None:
            assert math.isnan(value), (what, key, value)
        elif _SUMS.match(key):
            assert value == pytest.approx(metrics[key], rel=1e-9, abs=1e-15), (what, key)
        else:
            assert value == metrics[key], (what, key, value, metrics[key])


def _fenced_blocks(text: str) -> list[str]:
    return [m.group(2) for m in re.finditer(r"^```(\w*)\n(.*?)^```$", text, re.S | re.M)]


def test_the_docs_show_the_shipped_files_verbatim():
    blocks = _fenced_blocks(DOC.read_text(encoding="utf-8"))
    for path in (LOOP_FILE, SCENARIO, SWEEP):
        assert path.read_text(encoding="utf-8") in blocks, f"docs/extending.md does not show {path.name} verbatim"
    text = DOC.read_text(encoding="utf-8")
    assert "ddmr run examples/extending/scenario.toml --out" in text
    assert "ddmr sweep examples/extending/sweep.toml --out" in text
    assert "\n## Plants\n" in text


def test_cli_run_tracks(tmp_path, capsys, single):
    out = tmp_path / "run"
    assert main(["run", str(SCENARIO), "--out", str(out)]) == 0, capsys.readouterr().err
    metrics = json.loads((out / "metrics.json").read_text())
    meta = json.loads((out / "metadata.json").read_text())
    assert metrics["status"] == "ok" and meta["status"] == "ok"
    assert meta["warnings"] == []
    # the resolved scenario names the loop's file absolutely, so the results stand on their own
    loop_file = (SCENARIO.parent / "damped_pi.py").resolve()
    assert f'velocity_loop = "{loop_file}:DampedPI"' in (out / "scenario.toml").read_text()
    assert metrics["max_position_error_late_m"] < 0.01          # capture radius: 2 cm
    assert metrics["capture_time_s"] is not None and metrics["capture_time_s"] < 3.0
    assert metrics["supply_saturated_fraction"] == 0.0
    assert metrics["payload1_recovery_time_s"] == 0.0           # the 4 kg payload never pushes it out
    # the CLI ran the single-run engine on the same scenario: the same numbers
    _, _, want = single
    assert {k: metrics[k] for k in want} == want


def test_every_engine_gives_the_single_run_metrics(single):
    spec, result, metrics = single
    assert result.ok
    other = build(load_scenario(SCENARIO, ["controller.damped_pi.bandwidth_v=10.0"]))
    other_result = other.simulate()
    other_metrics = run_metrics(other_result, other.metrics)
    assert other_metrics["max_position_error_late_m"] != metrics["max_position_error_late_m"]
    # SIMD lanes: at least MIN_LANE_RUNS runs of the loop, one with another gain
    specs = [spec] * max(4, MIN_LANE_RUNS) + [other]
    lanes = simulate_batch(specs)
    assert lanes["ok"].all()
    for i, s in enumerate(specs):
        r, m = (result, metrics) if s is spec else (other_result, other_metrics)
        _assert_same_as_single({k: lanes[k][i] for k in METRIC_KEYS}, s, r, m, f"lanes, run {i}")
    # fewer runs than pay for a group of lanes: run by run through the single-run loop
    alone = simulate_batch([spec])
    assert alone["ok"].all()
    _assert_same_as_single({k: alone[k][0] for k in METRIC_KEYS}, spec, result, metrics, "run by run")


def test_cli_sweep_runs(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["sweep", str(SWEEP), "--out", str(out)]) == 0, capsys.readouterr().err
    with open(out / "runs.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    keys = ("controller.damped_pi.bandwidth_v", "disturbances.payload[0].mass_kg")
    assert len(rows) == 48
    # the loop's file, made absolute against the base scenario (what the sweep ran)
    ran = f"{LOOP_FILE.resolve()}:DampedPI"
    assert {r["controller"] for r in rows} == {ran}
    assert all(r["ok"] == "True" for r in rows)
    assert sorted({float(r[keys[0]]) for r in rows}) == [5.0, 10.0, 20.0, 40.0]
    assert all(0.0 <= float(r[keys[1]]) < 12.0 for r in rows)
    summary = json.loads((out / "summary.json").read_text())[ran]
    assert summary["runs"] == 48 and summary["diverged_fraction"] == 0.0 and summary["captured_fraction"] == 1.0
    assert (out / "figures").is_dir() and any((out / "figures").iterdir())
    # a run of the sweep is the single run of the same draws
    row = rows[0]
    spec = build(load_scenario(SCENARIO, [f"{k}={float(row[k])!r}" for k in keys]))
    want = run_metrics(spec.simulate(), spec.metrics)
    for key in ("max_position_error_late_m", "capture_time_s", "e_y_max", "tau_R_peak_nm",
                "payload1_max_position_error_m"):
        assert float(row[key]) == want[key], key


_CACHED_RUN = """
import sys
from ddmr.scenario import build, load_scenario
from ddmr.sim.kernels import kernels
spec = build(load_scenario(sys.argv[1]))
assert spec.simulate().ok
hits = kernels(spec.controller.consts(spec.plant))["run_segment"].stats.cache_hits
print(sum(hits.values()))
"""


def test_a_users_kernels_are_cached_per_version_of_their_file(tmp_path, monkeypatch):
    import os
    import subprocess
    import sys

    def run(script, *args):
        done = subprocess.run([sys.executable, "-c", script, *map(str, args)], capture_output=True, text=True,
                              timeout=300, env={k: v for k, v in os.environ.items() if k != "DDMR_CACHE_DIR"})
        assert done.returncode == 0, done.stderr
        return done.stdout

    # a new process loads the kernels that an earlier one compiled (these tests, or its first run)
    if int(run(_CACHED_RUN, SCENARIO).split()[-1]) == 0:
        assert int(run(_CACHED_RUN, SCENARIO).split()[-1]) == 1
    # and a process that has not imported the user's file still reads ddmr's own cache (a
    # kernel compiled for the user's type into it would make its index unreadable here)
    # ... and loads ddmr's own kernels from it (compiled by this test session before, or by
    # its first run here): a type numba cannot pickle by name would miss every time
    paper = ROOT / "src" / "ddmr" / "scenarios" / "paper_nominal_pid.toml"
    status, hits = run(_PAPER_RUN, paper).split()[-2:]
    if hits == "0":
        status, hits = run(_PAPER_RUN, paper).split()[-2:]
    assert status == "ok" and int(hits) >= 1
    # an edit to the loop's file (or another ddmr) is a new version: a cache directory of its own
    from ddmr.control.user import resolve_loop
    from ddmr.control import Backstepping
    from ddmr.sim.kernels import cache_dir
    monkeypatch.setenv("DDMR_CACHE_DIR", str(tmp_path / "cache"))
    (tmp_path / "loop.py").write_bytes(LOOP_FILE.read_bytes())
    cls = resolve_loop("loop.py:DampedPI", tmp_path)
    first = cache_dir(cls, Backstepping)
    assert first == cache_dir(cls, Backstepping) and first.parent == tmp_path / "cache" / "kernels"
    (tmp_path / "loop.py").write_text(LOOP_FILE.read_text() + "\n# edited\n")
    assert cache_dir(cls, Backstepping) != first


_PAPER_RUN = """
import sys
from ddmr.scenario import build, load_scenario
from ddmr.sim import loop
ok = build(load_scenario(sys.argv[1])).simulate().ok
print("ok" if ok else "failed", sum(loop.run_segment.stats.cache_hits.values()))
"""


def test_ddmrs_own_kernels_are_stamped_with_the_whole_package(tmp_path):
    # numba stamps a cached function with its own file only; an inlined callee's file that
    # changed (an upgrade, an edit) would leave stale machine code: every ddmr kernel's stamp
    # is the hash of all of ddmr's source instead
    from ddmr._jit import source_hash
    from ddmr.sim import lanes, loop
    for kernel in (loop.run_kernel, lanes.lanes_kernel, lanes.log_metrics):
        assert kernel._cache._impl.locator.get_source_stamp() == ("ddmr", source_hash())
    # the hash sees a change in any file that can hold compiled code, and nothing else
    for name in ("a.py", "sub/b.py"):
        (tmp_path / name).parent.mkdir(exist_ok=True)
        (tmp_path / name).write_text("from .._jit import jit_inline\nx = 1\n")
    (tmp_path / "report.py").write_text("import json\n")
    before = source_hash(tmp_path)
    (tmp_path / "notes.txt").write_text("not source")
    (tmp_path / "report.py").write_text("import json  # no compiled code here, though numba and _jit are named\n")
    assert source_hash(tmp_path) == before
    (tmp_path / "sub" / "b.py").write_text("from .._jit import jit_inline\nx = 2\n")
    assert source_hash(tmp_path) != before


def test_ddmr_tune_tunes_it(tmp_path):
    # issue 13: ddmr tune on the loop, named as its scenario names it
    sweep = tmp_path / "robust.toml"
    sweep.write_text('scenario = "ignored.toml"\nruns = 4\nseed = 5\n[parameters]\n'
                     '"disturbances.mismatch.chassis_mass_kg" = { dist = "uniform", low = 0.9, high = 1.1 }\n')
    assert main(["tune", str(SCENARIO), "--set", "simulation.duration_s=2", "--set", "metrics.late_after_s=1",
                 "--set", "disturbances.payload[0].time_s=1",
                 "--loop", "damped_pi.py:DampedPI", "--robust", str(sweep), "--trials", "3",
                 "--out", str(tmp_path / "user")]) == 0
    doc = json.loads((tmp_path / "user" / "tuning.json").read_text())
    tuned = load_scenario(tmp_path / "user" / "tuned.toml")
    assert set(doc["best"]) == {"bandwidth_v", "bandwidth_w"}
    assert tuned.controller.loop_section().bandwidth_v == pytest.approx(doc["best"]["bandwidth_v"])
