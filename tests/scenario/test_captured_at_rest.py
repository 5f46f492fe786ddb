""""Captured" only by parking at the path's end is not a capture (issue 22 item 14): a run
warns, and a sweep's captured_fraction leaves it out (captured_at_rest_fraction counts it).
The sweep's summary table lines up. Hand values: 4 runs with capture times 1, 39.8, NaN, 0
against a path that ends at 38.2 s: captured 2/4 (1 and 0), at rest 1/4 (39.8)."""

import re

import numpy as np

from ddmr.analysis.sweep_report import controller_summary, path_end_times, summary_table
from ddmr.scenario import validate_data
from ddmr.scenario.checks import outcome_warnings, path_end_s
from ddmr.sim.batch import METRIC_KEYS
from ddmr.sweep.spec import Column

LEG = {"kind": "waypoints", "points_m": [[0.0, 0.0], [4.0, 0.0]], "speed_m_s": 0.5}


def _metrics(capture):
    return {"capture_time_s": capture, "max_position_error_late_m": 0.01}


def test_a_capture_after_the_path_ended_is_warned_about():
    s = validate_data({"trajectory": LEG, "simulation": {"duration_s": "auto"}})
    end = path_end_s(s)
    assert 8.0 < end < s.simulation.duration_s                       # 4 m at 0.5 m/s, speeding up and slowing down
    (w,) = outcome_warnings(s, _metrics(end + 0.5))
    assert w.startswith(f"the robot captured the path only after it ended: its position error stayed below "
                        f"metrics.capture_radius_m = 0.05 m from t = {end + 0.5:.4g} s, after the reference stopped "
                        f"at its last waypoint at {end:.4g} s")
    assert outcome_warnings(s, _metrics(end - 0.5)) == []
    assert outcome_warnings(s, _metrics(0.0)) == []


def test_a_path_that_never_ends_has_no_parking():
    s = validate_data({})                                                # the paper's sine then line
    assert path_end_s(s) is None
    assert outcome_warnings(s, _metrics(19.9)) == []


def _per_run(capture):
    n = len(capture)
    m = {k: np.full(n, 0.01) for k in METRIC_KEYS}
    m["capture_time_s"] = np.array(capture, dtype=float)
    m["ok"] = np.ones(n, dtype=bool)
    return m


def test_a_sweep_counts_only_captures_while_tracking():
    m = _per_run([1.0, 39.8, np.nan, 0.0])
    s = controller_summary(m, np.full(4, 38.2))
    assert s["captured_fraction"] == 0.5 and s["captured_at_rest_fraction"] == 0.25
    s = controller_summary(m)                                                      # no path end: every capture counts
    assert s["captured_fraction"] == 0.75 and s["captured_at_rest_fraction"] == 0.0


def test_path_end_times_follow_a_drawn_speed():
    resolved = validate_data({"trajectory": LEG}).model_dump(mode="json", exclude_none=True)
    one = validate_data({"trajectory": LEG, "simulation": {"duration_s": "auto"}})
    ends = path_end_times(resolved, {}, 3)
    assert ends.tolist() == [path_end_s(one)] * 3
    drawn = {"trajectory.speed_m_s": Column(np.array([0, 1, 0]), (0.5, 0.25))}
    ends = path_end_times(resolved, drawn, 3)
    slow = path_end_s(validate_data({"trajectory": {**LEG, "speed_m_s": 0.25}}))
    assert ends.tolist() == [path_end_s(one), slow, path_end_s(one)] and slow > path_end_s(one)
    paper = validate_data({}).model_dump(mode="json", exclude_none=True)
    assert np.isinf(path_end_times(paper, {}, 2)).all()


def test_the_summary_table_lines_up_with_long_loop_names():
    s = controller_summary(_per_run([1.0, 2.0]))
    text = summary_table({"pid": s, "computed_torque": s, "/a/long/path/my_loop.py:MyLoop": s})
    lines = text.splitlines()
    assert len(lines) == 4 and len({len(line) for line in lines}) == 1     # every row as wide as the header

    def right_edges(line):           # cells are separated by two spaces or more ("at rest" is one cell)
        return tuple(m.end() for m in re.finditer(r"\S+(?: \S+)*", line))
    assert len({right_edges(line) for line in lines}) == 1               # each column ends where its header does
    assert len(right_edges(lines[0])) == 7
    assert re.split(r"  +", lines[0].strip())[:4] == ["controller", "runs", "captured", "at rest"]
