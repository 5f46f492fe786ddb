"""``ddmr report`` and ``ddmr animate`` on damaged results directories, and on diverged runs.

Two real runs are written once: a 2 s run of the shipped template and a run that diverges.
Each damage of the table is applied to a fresh copy; both commands must then refuse it with
one line naming the file (and the key, line or column), exit 2, and write nothing. A diverged
run, however its last (diverged) row looks, is a result: both commands draw it up to the
divergence and mark it.
"""

import json
import math
import shutil
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from ddmr.analysis.animate import Animation
from ddmr.analysis.report import build_report, plot_specs
from ddmr.analysis.results import load_results
from ddmr.cli import main
from ddmr.sim.engine import SIGNAL_UNITS

TEMPLATE = Path(str(resources.files("ddmr") / "scenarios" / "paper_nominal_pid.toml"))
# The omega loop on the torque plant, sampled at 1 ms, is stable for kp below about 20
# (tests/scenario/test_run.py); just above it the state grows slowly and leaves the bounds
# after about a hundred samples: a divergence with something to draw before it.
DIVERGE = ["--set", "actuator.kind=torque", "--set", "actuator.torque_limit_nm=1e6",
           "--set", "controller.velocity_loop=pid", "--set", "controller.pid.ki=0",
           "--set", "controller.pid.kd=0", "--set", "simulation.mode=sampled",
           "--set", "simulation.duration_s=2.0", "--set", "output.figures=false",
           "--set", "controller.pid.kp=20.5"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("runs")
    both = ["--set", "output.csv=true"]      # the parquet (read first) and the CSV
    assert main(["run", str(TEMPLATE), "--out", str(base / "ok"), "--set", "simulation.duration_s=2",
                 "--set", "output.figures=false", *both]) == 0
    assert main(["run", str(TEMPLATE), "--out", str(base / "diverged"), *DIVERGE, *both]) == 1
    meta = json.loads((base / "diverged" / "metadata.json").read_text())
    assert meta["status"] == "diverged" and 10 < meta["samples"] < 2001, meta
    assert (base / "ok" / "timeseries.parquet").exists(), "these tests need pyarrow"
    return base


# ---------------------------------------------------------------- damages

def _lines(d, name="timeseries.csv"):
    return (d / name).read_text().splitlines(keepends=True)


def _csv_only(d):
    """Read the CSV: without the parquet, which is read first."""
    (d / "timeseries.parquet").unlink(missing_ok=True)


def _edit_csv(d, edit):
    _csv_only(d)
    lines = _lines(d)
    (d / "timeseries.csv").write_text("".join(edit(lines)))


def _set_cell(d, row, column, value):
    """Set ``column`` of data row ``row`` (0 = first sample) of timeseries.csv."""
    def edit(lines):
        j = lines[0].rstrip("\n").split(",").index(column)
        cells = lines[row + 1].rstrip("\n").split(",")
        cells[j] = value
        lines[row + 1] = ",".join(cells) + "\n"
        return lines
    _edit_csv(d, edit)


def _edit_json(name, edit):
    def damage(d):
        doc = json.loads((d / name).read_text())
        doc = edit(doc)
        (d / name).write_text(json.dumps(doc) if not isinstance(doc, str) else doc)
    return damage


def _without(key):
    def edit(doc):
        doc.pop(key)
        return doc
    return edit


def _with(**kv):
    def edit(doc):
        doc.update(kv)
        return doc
    return edit


def _replace_in(name, old, new):
    def damage(d):
        text = (d / name).read_text()
        assert old in text
        (d / name).write_text(text.replace(old, new, 1))
    return damage


def _write(name, data: bytes):
    return lambda d: (d / name).write_bytes(data)


def _sparse(name, size):
    def damage(d):
        with open(d / name, "r+b") as fh:
            fh.truncate(size)
    return damage


def _parquet_rows(d, keep):
    import pyarrow.parquet as pq
    table = pq.read_table(d / "timeseries.parquet")
    pq.write_table(table.slice(0, keep), d / "timeseries.parquet")


def _both_cut(d):
    _parquet_rows(d, 1000)
    (d / "timeseries.csv").write_text("".join(_lines(d)[:1001]))


def _old_metadata(d):
    """metadata.json as ddmr wrote it before it had samples, t_end_s and diverged_at_s."""
    _edit_json("metadata.json", lambda m: {k: v for k, v in m.items()
                                           if k not in ("samples", "t_end_s", "diverged_at_s")})(d)


NESTED = b"[" * 100_000 + b"]" * 100_000

# (id, which run, damage, the file named, expected text)
DAMAGES = [
    # -- the time series against the metadata (issue 9, item 6)
    ("csv cut at a row boundary", "ok", lambda d: _edit_csv(d, lambda ls: ls[:1001]), "timeseries.csv",
     "timeseries.csv: holds 1,000 rows, metadata.json says 2,001 samples (t = 0 to 2 s); the file was cut"),
    ("parquet and csv cut alike", "ok", _both_cut, "timeseries.parquet",
     "timeseries.parquet: holds 1,000 rows, metadata.json says 2,001 samples"),
    ("csv cut, parquet intact", "ok", lambda d: (d / "timeseries.csv").write_text("".join(_lines(d)[:1001])),
     "timeseries.csv", "timeseries.csv: holds 1,000 rows, timeseries.parquet 2,001: one of them was cut"),
    ("parquet cut, csv intact", "ok", lambda d: _parquet_rows(d, 1500), "timeseries.parquet",
     "timeseries.parquet: holds 1,500 rows, metadata.json says 2,001 samples"),
    ("rows out of time order", "ok", lambda d: _edit_csv(d, lambda ls: ls[:10] + [ls[11], ls[10]] + ls[12:]),
     "timeseries.csv", "timeseries.csv: line 12: t = 0.009 after 0.01: rows out of time order"),
    ("t not starting at 0", "ok", lambda d: _set_cell(d, 0, "t", "0.5"), "timeseries.csv",
     "timeseries.csv: line 2: t = 0.5, expected 0: a run starts at t = 0"),
    ("a negative last t", "ok", lambda d: _set_cell(d, 2000, "t", "-1"), "timeseries.csv",
     "timeseries.csv: line 2002: t = -1 after 1.999: rows out of time order"),
    ("a NaN t", "ok", lambda d: _set_cell(d, 7, "t", "nan"), "timeseries.csv",
     "timeseries.csv: line 9: t = nan, expected a finite time"),
    ("last t edited", "ok", lambda d: _set_cell(d, 2000, "t", "2.5"), "timeseries.csv",
     "timeseries.csv: ends at t = 2.5 s, metadata.json says 2 s"),
    ("old directory (no samples key), cut", "ok",
     lambda d: (_old_metadata(d), _edit_csv(d, lambda ls: ls[:1001])),
     "timeseries.csv", "holds 1,000 rows, the scenario's duration_s / control_period_s give 2,001 samples"),
    # -- hand-edited values (item 9)
    ("NaN x in an ok run", "ok", lambda d: _set_cell(d, 100, "x", "nan"), "timeseries.csv",
     "timeseries.csv: line 102, column x: x = nan at t = 0.1 s, not finite, in a run that did not diverge"),
    ("inf y in an ok run", "ok", lambda d: _set_cell(d, 2000, "y", "inf"), "timeseries.csv",
     "timeseries.csv: line 2002, column y: y = inf at t = 2 s, not finite"),
    ("huge x_r in an ok run", "ok", lambda d: _set_cell(d, 5, "x_r", "1e300"), "timeseries.csv",
     "column x_r: x_r = 1e+300 at t = 0.005 s, out of range (|x_r| <= 1e+09)"),
    ("a word in the series", "ok", lambda d: _set_cell(d, 3, "theta", "zz"), "timeseries.csv",
     f"timeseries.csv: line 5: expected {len(SIGNAL_UNITS)} numbers; column theta is not a number: 'zz'"),
    ("a row too short", "ok", lambda d: _edit_csv(d, lambda ls: ls[:5] + ["0.004,1,2\n"] + ls[6:]),
     "timeseries.csv", f"timeseries.csv: line 6: expected {len(SIGNAL_UNITS)} numbers, got 3 values"),
    ("a column named twice", "ok", lambda d: _edit_csv(d, lambda ls: [ls[0].replace(",y,", ",x,", 1)] + ls[1:]),
     "timeseries.csv", "timeseries.csv: line 1: the column 'x' appears twice"),
    ("no x column", "ok", lambda d: _edit_csv(d, lambda ls: [ls[0].replace(",x,", ",xx,", 1)] + ls[1:]),
     "timeseries.csv", "timeseries.csv: lacks the signal(s) x"),
    ("empty csv", "ok", lambda d: (_csv_only(d), (d / "timeseries.csv").write_text("")), "timeseries.csv",
     "timeseries.csv: empty file"),
    ("binary csv", "ok", lambda d: (_csv_only(d), (d / "timeseries.csv").write_bytes(b"t,x\n\xff\xfe\x00garbage")),
     "timeseries.csv", "timeseries.csv: cannot read it (not UTF-8 text"),
    ("csv larger than its rows can be", "ok", lambda d: (_csv_only(d), _sparse("timeseries.csv", 3_000_000)(d)),
     "timeseries.csv", f"timeseries.csv: 3,000,000 bytes, more than 2,001 rows of {len(SIGNAL_UNITS)} numbers can take"),
    ("parquet of random bytes", "ok", _write("timeseries.parquet", bytes(range(256)) * 40), "timeseries.parquet",
     "timeseries.parquet: cannot read it (ArrowInvalid); if timeseries.csv is intact, remove the parquet file"),
    # -- scenario.toml
    ("a string for a number in scenario.toml", "ok",
     _replace_in("scenario.toml", "wheel_radius_m = 0.1", 'wheel_radius_m = "big"'), "scenario.toml",
     "scenario.toml: robot.wheel_radius_m: Input should be a valid number (got 'big')"),
    ("an unknown key in scenario.toml", "ok", _replace_in("scenario.toml", "[robot]\n", "[robot]\nwheels = 3\n"),
     "scenario.toml", "scenario.toml: robot.wheels: unknown key"),
    ("two problems in scenario.toml", "ok",
     lambda d: (_replace_in("scenario.toml", "wheel_radius_m = 0.1", 'wheel_radius_m = "big"')(d),
                _replace_in("scenario.toml", "gear_ratio = 30.0", "gear_ratio = -1.0")(d)), "scenario.toml",
     "(and 1 more problem: `ddmr validate"),
    ("scenario.toml not TOML", "ok", _write("scenario.toml", b"name = \n"), "scenario.toml",
     "scenario.toml: TOML syntax error: Invalid value"),
    ("scenario.toml nested deeply", "ok", _write("scenario.toml", b"x = " + NESTED[:20_000] + NESTED[-20_000:] + b"\n"),
     "scenario.toml", "scenario.toml: tables or arrays nested more than 32 levels deep"),
    ("scenario.toml binary", "ok", _write("scenario.toml", b"\x00\xff\xfe\x89PNG"), "scenario.toml",
     "scenario.toml: not UTF-8 text (byte 1)"),
    ("scenario.toml of 20 MB", "ok", _sparse("scenario.toml", 20_000_000), "scenario.toml",
     "scenario.toml: 20,000,000 bytes is larger than the limit for an input file (16,777,216 bytes)"),
    ("scenario.toml is a directory", "ok", lambda d: ((d / "scenario.toml").unlink(), (d / "scenario.toml").mkdir()),
     "scenario.toml", "scenario.toml: is a directory, not a scenario file"),
    # -- metrics.json
    ("a string in metrics.json", "ok", _edit_json("metrics.json", _with(e_x_rms="big")), "metrics.json",
     "metrics.json: e_x_rms: expected a number or null, got 'big'"),
    ("true in metrics.json", "ok", _edit_json("metrics.json", _with(capture_time_s=True)), "metrics.json",
     "metrics.json: capture_time_s: expected a number or null, got True"),
    ("a nested value in metrics.json", "ok", _edit_json("metrics.json", _with(e_y_max={"a": [1]})), "metrics.json",
     "metrics.json: e_y_max: expected a number or null, got {'a': [1]}"),
    ("status a number in metrics.json", "ok", _edit_json("metrics.json", _with(status=1)), "metrics.json",
     "metrics.json: status: expected a string, got 1"),
    ("metrics.json a list", "ok", _write("metrics.json", b"[1, 2]"), "metrics.json",
     "metrics.json: expected a JSON object, got list"),
    ("metrics.json nested 100,000 deep", "ok", _write("metrics.json", NESTED), "metrics.json",
     "metrics.json: cannot read it (nested more than 32 levels deep)"),
    ("metrics.json nested 40 deep", "ok", _write("metrics.json", b'{"a": ' + b"[" * 40 + b"]" * 40 + b"}"),
     "metrics.json", "metrics.json: cannot read it (nested more than 32 levels deep)"),
    ("metrics.json not JSON", "ok", _write("metrics.json", b"{oops"), "metrics.json",
     "metrics.json: cannot read it (JSONDecodeError"),
    ("metrics.json missing", "ok", lambda d: (d / "metrics.json").unlink(), "metrics.json",
     "not a run directory (no metrics.json)"),
    # -- metadata.json
    ("status missing from metadata.json", "ok", _edit_json("metadata.json", _without("status")), "metadata.json",
     'metadata.json: status: missing (expected "ok" or "diverged")'),
    ("status unknown in metadata.json", "ok", _edit_json("metadata.json", _with(status="fine")), "metadata.json",
     "metadata.json: status: expected \"ok\" or \"diverged\", got 'fine'"),
    ("samples a string", "ok", _edit_json("metadata.json", _with(samples="many")), "metadata.json",
     "metadata.json: samples: expected a whole number from 1 to 10,000,001, got 'many'"),
    ("samples a float", "ok", _edit_json("metadata.json", _with(samples=2001.0)), "metadata.json",
     "metadata.json: samples: expected a whole number"),
    ("samples edited", "ok", _edit_json("metadata.json", _with(samples=5000)), "metadata.json",
     "metadata.json: samples: 5,000, but scenario.toml's simulation.duration_s = 2 s at control_period_s = 0.001 s "
     "make 2,001; one of them was edited"),
    ("duration edited in scenario.toml", "ok", _replace_in("scenario.toml", "duration_s = 2.0", "duration_s = 20.0"),
     "metadata.json", "metadata.json: samples: 2,001, but scenario.toml's simulation.duration_s = 20 s"),
    ("t_end_s a string", "ok", _edit_json("metadata.json", _with(t_end_s="2 s")), "metadata.json",
     "metadata.json: t_end_s: expected a finite number >= 0 [s], got '2 s'"),
    ("reason a number", "ok", _edit_json("metadata.json", _with(reason=3)), "metadata.json",
     "metadata.json: reason: expected a string or null, got 3"),
    ("metadata.json a list", "ok", _write("metadata.json", b"[]"), "metadata.json",
     "metadata.json: expected a JSON object, got list"),
    ("metadata.json of 17 MB", "ok", _sparse("metadata.json", 17_000_000), "metadata.json",
     "metadata.json: larger than 16,777,216 bytes, the limit for a JSON file"),
    ("metadata.json missing", "ok", lambda d: (d / "metadata.json").unlink(), "metadata.json",
     "not a run directory (no metadata.json)"),
    # -- a diverged run
    ("NaN x before the divergence", "diverged", lambda d: _set_cell(d, 3, "x", "nan"), "timeseries.csv",
     "timeseries.csv: line 5, column x: x = nan at t = 0.003 s, not finite, before the divergence at t = "),
    ("diverged run cut", "diverged", lambda d: _edit_csv(d, lambda ls: ls[:-5]), "timeseries.csv",
     "timeseries.csv: holds "),
    ("diverged_at_s edited", "diverged", _edit_json("metadata.json", _with(diverged_at_s=1.0)), "timeseries.parquet",
     "timeseries.parquet: ends at t = "),
    ("diverged_at_s a string", "diverged", _edit_json("metadata.json", _with(diverged_at_s="soon")), "metadata.json",
     "metadata.json: diverged_at_s: expected a finite number >= 0 [s], got 'soon'"),
]


def _fresh(runs, tmp_path, which):
    d = tmp_path / "damaged"
    shutil.copytree(runs / which, d)
    return d


def _refused(tmp_path, capsys, argv, out):
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert not out.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    assert captured.err.count("\n") == 1 and captured.err.startswith("ddmr: error: "), captured.err
    return captured.err


@pytest.mark.parametrize("which, damage, named, message", [d[1:] for d in DAMAGES], ids=[d[0] for d in DAMAGES])
def test_damaged_results_are_refused_in_one_line(runs, tmp_path, capsys, which, damage, named, message):
    d = _fresh(runs, tmp_path, which)
    damage(d)
    for command, out, extra in (("report", tmp_path / "r.html", []), ("animate", tmp_path / "a.gif", ["--fps", "2"])):
        err = _refused(tmp_path, capsys, [command, str(d), "--out", str(out), *extra], out)
        assert message in err, (command, err)
        assert f"{d / named}" in err or f"{d}: " in err, (command, err)


def test_a_directory_written_before_samples_existed_is_read(runs, tmp_path, capsys):
    d = _fresh(runs, tmp_path, "ok")
    _old_metadata(d)
    assert main(["report", str(d), "--out", str(tmp_path / "r.html")]) == 0
    assert len(load_results([d]).runs[0].t_s) == 2001


# ---------------------------------------------------------------- a reproduction's metrics.json

def _study(runs, tmp_path, edit=None):
    d = tmp_path / "study"
    shutil.copytree(runs / "ok", d / "runs" / "nominal_pid")
    doc = dict(gains="paper", setting=dict(label="continuous", why="as the paper"), assumptions=["motors"],
               runs=[dict(scenario="nominal", controller="pid")],
               claims=[dict(claim="PID tracks", evidence="it does", holds=True)])
    (d / "metrics.json").write_text(json.dumps(edit(doc) if edit else doc))
    return d


@pytest.mark.parametrize("edit, message", [
    (lambda doc: {**doc, "claims": {"a": 1}}, "metrics.json: claims: expected a list, got {'a': 1}"),
    (lambda doc: {**doc, "claims": [{"claim": "x", "evidence": "y"}]},
     "claims[0].holds: expected true or false, got None"),
    (lambda doc: {**doc, "claims": [7]}, "claims[0]: expected an object, got 7"),
    (lambda doc: {**doc, "runs": [{"scenario": 1, "controller": "pid"}]}, "runs[0].scenario: expected a string, got 1"),
    (lambda doc: {**doc, "setting": "fast"}, "setting: expected an object, got 'fast'"),
    (lambda doc: {**doc, "assumptions": [1]}, "assumptions: expected a list of strings, got [1]"),
])
def test_damaged_reproduction_metrics_are_refused(runs, tmp_path, capsys, edit, message):
    d = _study(runs, tmp_path, edit)
    out = tmp_path / "r.html"
    err = _refused(tmp_path, capsys, ["report", str(d), "--out", str(out)], out)
    assert f"{d / 'metrics.json'}: " in err and message in err, err


def test_a_reproduction_as_written_is_read(runs, tmp_path, capsys):
    d = _study(runs, tmp_path)
    assert main(["report", str(d), "--out", str(tmp_path / "r.html")]) == 0
    assert "PID tracks" in (tmp_path / "r.html").read_text()


# ---------------------------------------------------------------- a diverged run is a result

LAST_ROW = [("as written", None), ("x NaN", "nan"), ("x inf", "inf"), ("x -inf", "-inf"), ("x 1e300", "1e300")]


@pytest.mark.parametrize("how, x", LAST_ROW, ids=[c[0] for c in LAST_ROW])
def test_a_diverged_run_reports_and_animates_up_to_the_divergence(runs, tmp_path, capsys, how, x):
    d = _fresh(runs, tmp_path, "diverged")
    meta = json.loads((d / "metadata.json").read_text())
    if x is not None:                        # the diverged state, however it looks
        _set_cell(d, meta["samples"] - 1, "x", x)
        _set_cell(d, meta["samples"] - 1, "y", x)
    t_div = meta["diverged_at_s"]
    mark = f"paper-nominal-pid diverged at t = {t_div:.4g} s"
    assert main(["report", str(d), "--out", str(tmp_path / "r.html")]) == 0
    assert main(["animate", str(d), "--out", str(tmp_path / "a.gif"), "--fps", "20"]) == 0
    assert capsys.readouterr().err == ""
    text = (tmp_path / "r.html").read_text()
    assert f"{mark}: drawn up to its last sample before the divergence" in text
    specs = plot_specs(text)
    for fid in ("errors", "velocities", "torques"):
        layout = specs[fid]["layout"]
        assert any(math.isclose(s["x0"], t_div) for s in layout["shapes"]), fid
        assert any(mark in a["text"] for a in layout["annotations"]), fid
    path = specs["path"]["data"]
    cross = [tr for tr in path if tr.get("name") == mark]
    assert len(cross) == 1 and cross[0]["marker"]["symbol"] == "x"
    with Image.open(tmp_path / "a.gif") as im:
        assert im.n_frames == math.floor(t_div * 20 + 1e-9) + 1


def test_the_animation_marks_the_divergence(runs, tmp_path):
    d = _fresh(runs, tmp_path, "diverged")
    _set_cell(d, json.loads((d / "metadata.json").read_text())["samples"] - 1, "x", "nan")
    run = load_results([d]).runs[0]
    meta = run.meta
    assert run.diverged_at_s == meta["diverged_at_s"]
    assert len(run.t_s) == meta["samples"] - 1                   # up to the last sample before
    assert np.isfinite(run.signals["x"]).all()
    anim = Animation([run], fps=50)
    mark = f"paper-nominal-pid diverged at t = {run.diverged_at_s:.4g} s"
    assert [t.get_text() for t in anim.legend.get_texts()][0] == \
        f"paper-nominal-pid\n(diverged at t = {run.diverged_at_s:.4g} s)"
    anim.frame(0.5 * run.diverged_at_s)
    assert not anim.alert.get_visible() and anim.robots[0]["cross"].get_xdata() == []
    rgb = anim.frame(run.diverged_at_s)
    assert anim.alert.get_visible() and anim.alert.get_text() == mark
    cx, cy = anim.robots[0]["cross"].get_data()
    assert (cx[0], cy[0]) == (run.signals["x"][-1], run.signals["y"][-1])   # where it was last seen
    assert rgb.shape == (540, 960, 3)
    # the build_report of the same run marks it too
    assert mark in build_report(load_results([d]))


def test_a_diverged_run_written_before_samples_existed_is_read(runs, tmp_path, capsys):
    d = _fresh(runs, tmp_path, "diverged")
    samples = json.loads((d / "metadata.json").read_text())["samples"]
    _old_metadata(d)
    run = load_results([d]).runs[0]
    assert len(run.t_s) == samples - 1 and run.diverged_at_s == pytest.approx((samples - 1) * 1e-3)
    assert main(["animate", str(d), "--out", str(tmp_path / "a.gif"), "--fps", "20"]) == 0
