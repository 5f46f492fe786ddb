"""The HTML report read as data: its tables, its embedded plots, its claims."""

import base64
import json
import re
import subprocess
import sys

import numpy as np
import pytest

from ddmr.analysis.report import MAX_POINTS, best_columns, build_report, decimate, plot_specs, write_report
from ddmr.analysis.results import Results, RunData, load_results
from ddmr.cli import main


def _array(v) -> np.ndarray:
    if isinstance(v, dict):           # plotly >= 6: {"dtype": "f4", "bdata": base64}
        return np.frombuffer(base64.b64decode(v["bdata"]), dtype=v["dtype"])
    return np.asarray(v, float)


def test_every_plot_has_its_traces_with_the_right_lengths(short_runs):
    results = load_results(short_runs)
    specs = plot_specs(build_report(results))
    assert list(specs) == ["path", "errors", "velocities", "voltages", "currents", "torques"]
    n = len(results.runs[0].t_s)
    assert n == 1501 and n <= MAX_POINTS            # short runs: every sample is drawn
    for fid, spec in specs.items():
        names = [t["name"] for t in spec["data"]]
        for label in ("short-pid", "short-smc"):
            assert label in names, (fid, names)
        for trace in spec["data"]:
            x, y = _array(trace["x"]), _array(trace["y"])
            assert len(x) == len(y) > 0 and np.isfinite(y).all()
            if trace["mode"] == "lines":
                assert len(x) == n, (fid, trace["name"])
    per_axis = {fid: sorted(k for k in spec["layout"] if re.fullmatch(r"yaxis\d*", k)) for fid, spec in specs.items()}
    assert len(per_axis["errors"]) == 4 and len(per_axis["velocities"]) == 2
    # path: equal aspect, the reference, both runs and where the payload landed
    path = specs["path"]
    assert path["layout"]["xaxis"]["title"]["text"] == "x [m]" and path["layout"]["yaxis"]["title"]["text"] == "y [m]"
    assert path["layout"]["yaxis"]["scaleanchor"] == "x" and path["layout"]["yaxis"]["scaleratio"] == 1
    assert [t["name"] for t in path["data"]][:3] == ["reference", "short-pid", "short-smc"]
    markers = [t for t in path["data"] if t["mode"] == "markers"]
    k = int(np.searchsorted(results.runs[0].t_s, 1.5))
    assert _array(markers[0]["x"])[0] == pytest.approx(results.runs[0].signals["x"][k])
    # the payload time marked on every time axis; units on every y axis
    for fid in ("errors", "velocities", "voltages", "currents", "torques"):
        layout = specs[fid]["layout"]
        assert any(s["x0"] == 1.5 for s in layout["shapes"])
        assert any("payload lands" in a["text"] for a in layout["annotations"])
        bottom = f"xaxis{len(per_axis[fid])}"
        assert layout[bottom]["title"]["text"] == "t [s]"
        for ax in per_axis[fid]:
            assert re.search(r"\[.+\]", layout[ax]["title"]["text"]), (fid, ax)
    # velocities are drawn with their commands and the reference
    vel = [t["name"] for t in specs["velocities"]["data"]]
    assert "short-pid: command" in vel and "reference" in vel


def test_long_signals_are_reduced_to_their_envelope():
    rng = np.random.default_rng(0)
    y = np.sin(np.linspace(0, 40, 20001)) + rng.normal(0, 0.1, 20001)
    idx = decimate(len(y), y)
    assert len(idx) <= MAX_POINTS and idx[0] == 0 and idx[-1] == len(y) - 1
    assert np.all(np.diff(idx) > 0)
    assert y[idx].max() == y.max() and y[idx].min() == y.min()      # the envelope is kept
    path_idx = decimate(20001)
    assert len(path_idx) <= MAX_POINTS and path_idx[-1] == 20000


def _fake_run(label, **metrics):
    t = np.linspace(0, 1, 11)
    sig = {k: np.zeros(11) for k in ("x", "y", "theta", "x_r", "y_r")}
    return RunData(label=label, path=label, scenario={"name": label}, metrics=metrics, meta={"status": "ok"},
                   signals={"t": t, **sig})


def _best_cells(text):
    rows = re.findall(r"<tr data-metric='(\w+)'>(.*?)</tr>", text, re.S)
    return {key: [("best" in c) for c in re.findall(r"<td class='([^']*)'", body)] for key, body in rows}


def test_best_value_marking_on_known_metrics():
    runs = (_fake_run("a", e_x_rms=0.2, capture_time_s=None, electrical_energy_j=5.0, supply_saturated_fraction=0.1,
                      tau_R_peak_nm=1.0),
            _fake_run("b", e_x_rms=0.1, capture_time_s=7.0, electrical_energy_j=5.0, supply_saturated_fraction=0.9,
                      tau_R_peak_nm=1.0),
            _fake_run("c", e_x_rms=0.3, capture_time_s=9.0, electrical_energy_j=4.0, supply_saturated_fraction=0.0,
                      tau_R_peak_nm=1.0))
    best = _best_cells(build_report(Results(runs=runs, sources=("x",))))
    assert best["e_x_rms"] == [False, True, False]
    assert best["capture_time_s"] == [False, True, False]       # never captured is not best
    assert best["electrical_energy_j"] == [False, False, True]
    assert best["supply_saturated_fraction"] == [False, False, False]   # no better direction
    assert best["tau_R_peak_nm"] == [False, False, False]       # all equal: nobody wins
    assert "e_y_rms" not in best                                # a metric no run has is left out


def test_best_columns():
    assert best_columns([3.0, 1.0, 2.0], "min") == {1}
    assert best_columns([float("nan"), 1.0, 2.0], "min") == {1}
    with pytest.raises(ValueError, match="better"):
        best_columns([1.0, 2.0], "max")


def test_reproduction_report_has_the_claims_it_computed(reproduction):
    text = (reproduction / "report.html").read_text()
    claims = json.loads((reproduction / "metrics.json").read_text())["claims"]
    table = re.search(r"<table id='claims'>(.*?)</table>", text, re.S).group(1)
    rows = re.findall(r"<tr><td>(.*?)</td><td>.*?</td><td class='(holds|fails)'>", table, re.S)
    assert len(rows) == len(claims) == 5
    for (claim, verdict), c in zip(rows, claims):
        assert claim == c["claim"].replace("'", "&#x27;")
        assert verdict == ("holds" if c["holds"] else "fails")
    assert [r.label for r in load_results([reproduction]).runs] == [
        "paper-nominal-pid", "paper-nominal-smc", "paper-payload-pid", "paper-payload-smc"]
    specs = plot_specs(text)
    assert all(len(s["data"]) >= 4 for s in specs.values())
    for trace in specs["errors"]["data"]:
        assert len(_array(trace["x"])) <= MAX_POINTS


def test_report_is_self_contained_and_deterministic(short_runs, tmp_path):
    results = load_results(short_runs, names=["pid", "smc"])
    a = write_report(results, tmp_path / "a.html").read_bytes()
    b = write_report(results, tmp_path / "b.html").read_bytes()
    assert a == b
    text = a.decode()
    assert not re.search(r"<(script|img|iframe)[^>]*\bsrc=", text)
    assert not re.search(r"<link\b", text)
    assert "Plotly.newPlot" in text and text.count("class='plot-spec'") == 6


def test_report_cli(short_runs, tmp_path, capsys):
    out = tmp_path / "r.html"
    assert main(["report", *map(str, short_runs), "--out", str(out), "--title", "PID vs SMC"]) == 0
    assert "<title>PID vs SMC</title>" in out.read_text()
    assert "wrote" in capsys.readouterr().out


_SERIES = "t,x,y,theta,x_r,y_r\n0,0,0,0,0,0\n0.001,0,0,0,0,0\n"


def _mini(d, *, scenario="[simulation]\nduration_s = 0.001\n", series=_SERIES, metrics='{"status": "ok"}',
          meta='{"status": "ok", "samples": 2, "t_end_s": 0.001}'):
    """A small hand-made run directory (2 samples, 1 ms), with one file replaced."""
    d.mkdir()
    for name, text in (("scenario.toml", scenario), ("timeseries.csv", series), ("metrics.json", metrics),
                       ("metadata.json", meta)):
        (d / name).write_text(text)


@pytest.mark.parametrize("make, message", [
    (lambda d: None, "no such results directory"),
    (lambda d: d.write_text("x"), "is a file, not a results directory"),
    (lambda d: d.mkdir(), "not a run directory (no scenario.toml)"),
    (lambda d: (d.mkdir(), (d / "scenario.toml").write_text("name = 'x'\n")), "no timeseries.csv"),
    (lambda d: _mini(d, scenario="name = \n"), "scenario.toml: TOML syntax error"),
    (lambda d: _mini(d, series="t,x\n0,1\n1,2\n"), "lacks the signal(s) y, theta, x_r, y_r"),
    (lambda d: _mini(d, series="t,x,y,theta,x_r,y_r\n0,0,0,0,0,0\n1,0,0,zz,0,0\n"),
     "line 3: expected 6 numbers; column theta is not a number: 'zz'"),
    (lambda d: _mini(d, metrics="{oops"), "metrics.json: cannot read it"),
    (lambda d: _mini(d, meta='{"status": "ok", "samples": 3}'),
     "metadata.json: samples: 3, but scenario.toml's simulation.duration_s = 0.001 s at control_period_s = 0.001 s "
     "make 2; one of them was edited"),
])
def test_report_bad_input_is_one_line_exit_2_no_output(tmp_path, make, message):
    bad = tmp_path / "bad"
    make(bad)
    out = tmp_path / "r.html"
    res = subprocess.run([sys.executable, "-m", "ddmr.cli", "report", str(bad), "--out", str(out)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2, res.stderr
    assert res.stderr.count("\n") == 1 and res.stderr.startswith("ddmr: error: ")
    assert message in res.stderr and str(bad) in res.stderr
    assert not out.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_a_small_hand_made_run_directory_is_read(tmp_path, capsys):
    _mini(tmp_path / "mini")
    assert main(["report", str(tmp_path / "mini"), "--out", str(tmp_path / "r.html")]) == 0
    assert len(load_results([tmp_path / "mini"]).runs[0].t_s) == 2


def test_report_refuses_a_non_html_out(short_runs, tmp_path, capsys):
    assert main(["report", str(short_runs[0]), "--out", str(tmp_path / "r.png")]) == 2
    assert "--out must end in .html" in capsys.readouterr().err
