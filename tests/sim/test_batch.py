"""The batch engine against the single-run engine: same runs, same metrics."""

import math

import numpy as np
import pytest

from ddmr.analysis.metrics import run_metrics
from ddmr.scenario import build, validate_data
from ddmr.sim.batch import LANES, METRIC_KEYS, log_metrics, simulate_batch
from ddmr.sim.engine import LOG_LABELS


def _spec(**sections):
    # an explicit substeps: runs whose plants differ would get different "auto" counts
    doc = {**sections, "simulation": {"duration_s": 12.0, "substeps": 4, **sections.get("simulation", {})}}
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
        want = run_metrics(single, spec.metrics)
        for key in METRIC_KEYS:
            got = batch[key][i]
            if want.get(key) is None:
                assert math.isnan(got), (i, key, got)
            else:
                # the same kernels and the same metric functions run both: bit for bit
                assert got == want[key], (i, key)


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
    res = simulate_batch([bad, good])       # (two runs: run by run, through the single-run loop)
    assert res["ok"].tolist() == [False, True]
    assert math.isnan(res["capture_time_s"][0])
    _assert_diverged_metrics(res, 0, bad)


def _assert_diverged_metrics(res, i, spec):
    """Run ``i`` of the batch ``res`` diverged and has the metrics ``ddmr run`` gives it: those
    of its samples before the divergence, checked against numpy on the single run's log."""
    single = spec.simulate()
    assert not single.ok and not res["ok"][i]
    want = run_metrics(single, spec.metrics)
    for key in METRIC_KEYS:
        assert (math.isnan(res[key][i]) if want.get(key) is None else res[key][i] == want[key]), key
    e = single["e_y"][:-1]                  # (the last row is the blow-up)
    assert res["e_y_max"][i] == np.abs(e).max()
    assert math.isclose(res["e_y_rms"][i], math.sqrt(np.mean(e * e)), rel_tol=1e-12)
    t = single.t_s[:-1]
    a = np.abs(e)
    assert math.isclose(res["e_y_iae"][i], float(np.sum(0.5 * (a[1:] + a[:-1]) * np.diff(t))), rel_tol=1e-9)
    assert math.isnan(res["max_position_error_late_m"][i]) and math.isnan(res["capture_time_s"][i])


def test_batch_rejects_mixed_timing():
    with pytest.raises(ValueError, match="same"):
        simulate_batch([_spec(), _spec(simulation={"duration_s": 5.0})])


@pytest.mark.parametrize("change, match", [
    (dict(substeps=0), r"run 1: `substeps` must be an integer >= 1, got 0"),
    (dict(control_period_s=-1e-3), r"run 1: `control_period_s` must be finite and > 0, got -0.001"),
    (dict(mode="hybrid"), r"run 1: `mode` must be one of"),
    (dict(initial_state=[0.0, 0.0]), r"run 1: `initial_state` must be 7 finite values"),
])
def test_a_hand_built_run_gets_the_single_runs_own_check(change, match):
    """simulate_batch checks each run's settings with the check ddmr.simulate makes, naming the run."""
    import dataclasses
    good = _spec()
    bad = dataclasses.replace(good, sim_kwargs={**good.sim_kwargs, **change})
    with pytest.raises((ValueError, TypeError), match=match.replace("run 1: ", "")):
        bad.simulate()                               # the same message, without the run's number
    with pytest.raises((ValueError, TypeError), match=match):
        simulate_batch([good, bad])


def test_batch_traces_are_the_logged_position_error():
    specs = _specs()[:2]
    res = simulate_batch(specs, trace_every=10)
    for i, spec in enumerate(specs):
        single = spec.simulate()
        assert np.array_equal(res["position_error_trace"][i], single["position_error"][::10])
    assert np.allclose(res["trace_t_s"], specs[0].simulate().t_s[::10])
    with pytest.raises(ValueError, match="trace_every"):
        simulate_batch(specs, trace_every=-1)


def _single_metrics(spec):
    """The batch's metric reduction on the single-run engine's full log."""
    r = spec.simulate()
    totals = r.meta["totals"]       # (the running peaks and squared integrals: only their last row is read)
    log = np.column_stack([r[name] if name in r.signals else np.full_like(r.t_s, totals.get(name, 0.0))
                           for name in LOG_LABELS])
    out = np.full(len(METRIC_KEYS), np.nan)
    landing = np.array([0, *r.meta["landing_steps"]], dtype=np.int64)
    log_metrics(log, log.shape[0], spec.sim_kwargs["control_period_s"], spec.plant.is_dc,
                spec.plant.input_limit, spec.metrics.late_after_s, spec.metrics.capture_radius_m, landing, out)
    return r.ok, out


@pytest.mark.parametrize("extra, actuator", [
    ({}, {}),
    ({"encoder": {"counts_per_rev": 2048}, "control_delay_samples": 2}, {}),
    ({"limits": {"linear": {"x": {"max_velocity": 0.4, "max_acceleration": 2.0}}}},
     {"kind": "torque", "torque_limit_nm": 2.0})])
def test_simd_lanes_equal_single_runs_bit_for_bit(extra, actuator):
    # more runs than one group of lanes, the last group partly filled, one run diverging
    # mid-group: each run's metrics are exactly those of its single run
    rng = np.random.default_rng(11)
    specs = []
    for j in range(LANES + 5):
        landing = "at_rest" if j % 4 == 1 else "with_robot"
        dist = {"payload": [{"mass_kg": float(rng.uniform(0, 2)), "time_s": float(rng.uniform(0, 5)),
                             "landing": landing}] + ([{"mass_kg": 0.3, "time_s": 4.5}] if j % 5 == 2 else []),
                "mismatch": {"armature_resistance_ohm": float(rng.uniform(0.8, 1.2))}, **extra}
        if j % 3 == 0:
            dist["noise"] = {"theta_rad": 0.001, "omega_rad_s": 0.02, "seed": j}
        pid = {"kp": 20.0, "ki": 65.0, "kd": 0.05} if j != 7 else {"kp": 400.0, "ki": 0.0, "kd": 0.0}
        # run 7: unsaturated, unstable
        if actuator:
            sections = {"actuator": {**actuator, "torque_limit_nm": 1e4 if j == 7 else 2.0}}
        else:
            sections = {"motors": {"supply_voltage_v": 1e4} if j == 7 else {}}
        specs.append(_spec(**sections,
                           controller={"velocity_loop": "pid" if j % 2 else "smc", "pid": pid,
                                       "smc": {"alpha_v": 100.0, "alpha_w": 100.0,
                                               "boundary_layer_v": 1.0, "boundary_layer_w": 1.0}},
                           disturbances=dist,
                           metrics={"late_after_s": float(rng.uniform(1, 5)), "capture_radius_m": float(rng.uniform(0.005, 0.05))},
                           simulation={"duration_s": 6.0, "substeps": 4,
                                       "initial_pose": [0.0, float(rng.normal(0, 0.1)), 0.0]}))
    batch = simulate_batch(specs, trace_every=50)
    assert not batch["ok"][7] and batch["ok"].sum() == len(specs) - 1
    for i, spec in enumerate(specs):
        ok, want = _single_metrics(spec)
        assert batch["ok"][i] == ok
        got = np.array([batch[key][i] for key in METRIC_KEYS])
        if ok:
            assert np.array_equal(got, want, equal_nan=True), i
            assert np.array_equal(batch["position_error_trace"][i], spec.simulate()["position_error"][::50])
        else:
            _assert_diverged_metrics(batch, i, spec)
            trace = batch["position_error_trace"][i]
            n = len(spec.simulate().t_s) - 1          # the samples before the divergence
            assert np.isfinite(trace[: (n - 1) // 50 + 1]).all() and np.isnan(trace[(n - 1) // 50 + 1:]).all()


def _compiled_laws():
    from ddmr.control import TRACKING_REGISTRY
    return [t for t, cls in TRACKING_REGISTRY.items() if not cls.single_run_only]


def _law_spec(t, v, j):
    ideal = {"actuator": {"kind": "velocity"}} if v == "none" else {}     # the wheels `none` drives
    return _spec(controller={"tracking": t, "velocity_loop": v, "pid": {"kp": 20.0, "ki": 65.0, "kd": 0.05}},
                 disturbances={"payload": [{"mass_kg": 0.25 * j, "time_s": 1.0}]},
                 simulation={"duration_s": 3.0, "initial_pose": [0.0, 0.02 * j, 0.0]}, **ideal)


# one law per test, so that the workers share them (each law compiles its own lane kernels)
@pytest.mark.parametrize("law", _compiled_laws())
def test_every_tracking_law_with_every_loop_is_its_single_run_in_both_batch_paths(law):
    # issue 12: each combination in one batch, enough runs of each for the SIMD lanes (the
    # kinds of both parts given to the lanes), and one run of each run by run
    from ddmr.control import REGISTRY
    from ddmr.sim.batch import MIN_LANE_RUNS
    assert len(_compiled_laws()) * sum(cls.builtin for cls in REGISTRY.values()) >= 12
    combos = [(law, v) for v in REGISTRY if REGISTRY[v].builtin]
    # run by run is run_kernel, the single run's own loop, for any type: two laws suffice
    # (each other law compiles its own copies of every kernel, tens of seconds in a cold CI)
    alone = [(t, v) for t, v in combos if t in ("kbbc", "ramsete")]
    batches = []
    for ideal in (False, True):                 # a batch holds one actuator kind: `none`'s apart
        mine = [c for c in combos if (c[1] == "none") == ideal]
        batches.append(([_law_spec(t, v, j) for t, v in mine for j in range(MIN_LANE_RUNS)],
                        [c for c in mine for _ in range(MIN_LANE_RUNS)]))
        mine = [c for c in alone if (c[1] == "none") == ideal]
        if mine:
            batches.append(([_law_spec(t, v, 1) for t, v in mine], mine))
    for specs, names in batches:
        batch = simulate_batch(specs)
        for i, s in enumerate(specs):
            ok, want = _single_metrics(s)
            assert ok and batch["ok"][i], names[i]
            got = np.array([batch[key][i] for key in METRIC_KEYS])
            assert np.array_equal(got, want, equal_nan=True), names[i]
    # and the law does its own thing: the same draw under KBBC gives other numbers
    if law != "kbbc":
        iae = METRIC_KEYS.index("e_y_iae")
        assert _single_metrics(_law_spec(law, "smc", 1))[1][iae] != _single_metrics(_law_spec("kbbc", "smc", 1))[1][iae]


def test_a_law_that_plans_in_python_is_refused_by_the_batch():
    # a law that plans in Python (NMPC) is refused, in one line that says where it runs
    from ddmr.control import TRACKING_REGISTRY
    planners = set(TRACKING_REGISTRY) - set(_compiled_laws())
    assert planners
    for t in planners:
        with pytest.raises(ValueError, match=f"run 1: tracking '{t}' runs only in the single-run engine"):
            simulate_batch([_law_spec("kbbc", "smc", 1), _law_spec(t, "smc", 1)])


def test_a_chaotic_run_is_its_single_run_in_both_batch_paths():
    # the paper's PID, unstable as a 1 kHz digital loop, saturates into a chaotic limit
    # cycle: any difference between the engines, down to one rounding (a stale cached kernel
    # did it once), grows to centimetres; the same code gives the same bits
    from pathlib import Path

    from ddmr.scenario import load_scenario
    from ddmr.sim.batch import MIN_LANE_RUNS
    path = Path(__file__).resolve().parents[2] / "src" / "ddmr" / "scenarios" / "paper_payload_pid.toml"
    spec = build(load_scenario(path, ['simulation.mode="sampled"']))
    ok, want = _single_metrics(spec)
    assert ok and want[METRIC_KEYS.index("max_position_error_late_m")] > 0.5      # far from the path
    for batch in (simulate_batch([spec] * MIN_LANE_RUNS), simulate_batch([spec])):
        for i in range(len(batch["ok"])):
            assert np.array_equal([batch[key][i] for key in METRIC_KEYS], want, equal_nan=True)
