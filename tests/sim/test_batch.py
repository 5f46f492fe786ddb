"""The batch engine against the single-run engine: same runs, same metrics."""

import math

import numpy as np
import pytest

from ddmr.analysis.metrics import run_metrics
from ddmr.scenario import build, validate_data
from ddmr.sim.batch import METRIC_KEYS, simulate_batch


def _spec(**sections):
    doc = {"simulation": {"duration_s": 12.0}, **sections}
    return build(validate_data(doc))


def _specs():
    out = []
    for loop in ("pid", "smc"):
        ctrl = {"velocity_loop": loop, "pid": {"kp": 20.0, "ki": 65.0, "kd": 0.05},
                "smc": {"alpha_v": 100.0, "alpha_w": 100.0, "boundary_layer_v": 1.0, "boundary_layer_w": 1.0}}
        out.append(_spec(controller=ctrl))
        out.append(_spec(controller=ctrl, disturbances={"payload": [{"mass_kg": 1.0, "time_s": 5.0}]}))
        out.append(_spec(controller=ctrl, robot={"chassis_mass_kg": 0.9},
                         disturbances={"payload": [{"mass_kg": 0.4, "time_s": 2.0, "offset_m": 0.05},
                                                   {"mass_kg": 0.3, "time_s": 7.5}],
                                       "mismatch": {"armature_resistance_ohm": 1.2},
                                       "noise": {"x_m": 0.002, "v_m_s": 0.01, "seed": 7}},
                         simulation={"duration_s": 12.0, "initial_pose": [0.1, -0.2, 0.3]}))
    return out


def test_batch_equals_single_runs():
    specs = _specs()
    batch = simulate_batch(specs)
    for i, spec in enumerate(specs):
        single = spec.simulate()
        assert batch["ok"][i] == single.ok
        want = run_metrics(single)
        for key in METRIC_KEYS:
            got = batch[key][i]
            if want[key] is None:
                assert math.isnan(got), (i, key, got)
            else:
                # the same kernel runs both: only the metric reduction differs (numba loops vs
                # numpy), which agrees to rounding
                assert got == pytest.approx(want[key], rel=1e-9, abs=1e-12), (i, key)


def test_batch_is_reproducible_and_independent_of_order():
    specs = _specs()
    a = simulate_batch(specs)
    b = simulate_batch(specs[::-1])
    for key in METRIC_KEYS:
        assert np.array_equal(a[key], b[key][::-1], equal_nan=True)


def test_batch_reports_divergence():
    # on a torque plant the sampled ω loop is unstable above kp* = 2 R M_ω/(L T) ≈ 20
    torque = {"kind": "torque", "torque_limit_nm": 1e6}
    bad = _spec(actuator=torque, controller={"pid": {"kp": 200.0, "ki": 0.0, "kd": 0.0}})
    good = _spec(actuator=torque, controller={"pid": {"kp": 10.0, "ki": 0.0, "kd": 0.0}})
    res = simulate_batch([bad, good])
    assert res["ok"].tolist() == [False, True]
    assert math.isnan(res["capture_time_s"][0])


def test_batch_rejects_mixed_timing():
    with pytest.raises(ValueError, match="same"):
        simulate_batch([_spec(), _spec(simulation={"duration_s": 5.0})])


def test_batch_traces_are_the_logged_position_error():
    specs = _specs()[:2]
    res = simulate_batch(specs, trace_every=10)
    for i, spec in enumerate(specs):
        single = spec.simulate()
        assert np.array_equal(res["position_error_trace"][i], single["position_error"][::10])
    assert np.allclose(res["trace_t_s"], specs[0].simulate().t_s[::10])
    with pytest.raises(ValueError, match="trace_every"):
        simulate_batch(specs, trace_every=-1)
