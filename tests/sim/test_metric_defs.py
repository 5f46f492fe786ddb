"""Each metric is one declaration that the engines, the units, the report and the ranking read."""

import math

import numpy as np

from ddmr import simulate
from ddmr.analysis.metrics import METRIC_UNITS, run_metrics
from ddmr.analysis.report import METRIC_ROWS
from ddmr.control import make_controller
from ddmr.model import Plant
from ddmr.sim.metric_defs import METRIC_KEYS, METRICS
from ddmr.model.state import TOTAL_LABELS
from ddmr.sim.streaming import series_metrics
from ddmr.trajectory import Circle


def test_every_metric_is_declared_once_with_its_unit_and_direction():
    assert [m.key for m in METRICS] == list(METRIC_KEYS) == list(METRIC_UNITS)
    assert len(set(METRIC_KEYS)) == len(METRIC_KEYS)
    for m in METRICS:
        assert m.unit and m.how and m.better in ("min", None), m
    assert {k for k, _, _ in METRIC_ROWS} <= set(METRIC_KEYS)
    assert [k for k, _, _ in METRIC_ROWS] == [m.key for m in METRICS if m.label]


def test_the_engine_fills_one_slot_per_declared_metric():
    """The compiled reduction writes exactly the declared metrics, each at its slot: an
    error's RMS is the RMS of its samples, a peak the largest |value| given."""
    n, period = 5, 0.5
    e_x = np.array([0.0, 0.1, -0.3, 0.2, 0.0])
    zeros = np.zeros(n)
    totals = np.zeros(len(TOTAL_LABELS))
    out = np.full(len(METRIC_KEYS), -7.0)
    series_metrics(n, period, e_x, zeros, zeros, np.abs(e_x), zeros, zeros, zeros, True, totals, 1.0,
                   1.0, 0.05, np.zeros(1, dtype=np.int64), out)
    assert not (out == -7.0).any()                          # every declared slot written (a value or NaN)
    got = dict(zip(METRIC_KEYS, out))
    assert math.isclose(got["e_x_rms"], math.sqrt(np.mean(e_x ** 2)), rel_tol=1e-15)
    assert got["e_x_max"] == 0.3 and got["e_y_max"] == 0.0
    # trapezoidal ∫|e_x| dt over the samples
    assert math.isclose(got["e_x_iae"], period * (np.abs(e_x).sum() - 0.5 * (abs(e_x[0]) + abs(e_x[-1]))),
                        rel_tol=1e-15)


def test_a_run_reports_the_declared_metrics_only():
    r = simulate(Plant(), make_controller("pid", "tuned"), Circle(radius_m=1.0, speed_m_s=0.3), duration_s=0.2)
    metrics = run_metrics(r)
    assert set(metrics) <= set(METRIC_KEYS)
    assert [k for k in METRIC_KEYS if not k.startswith("payload")] == list(metrics)
