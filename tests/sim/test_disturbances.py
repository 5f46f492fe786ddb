"""Disturbances: payload events (with offset), noise, encoders, delay and command limits."""

import math

import numpy as np
import pytest

from ddmr import Line, Payload, Plant, RobotParams, SineThenLine, make_controller, replay, simulate
from ddmr.model.params import MotorParams
from ddmr.sim.disturbances import CommandLimits, Disturbances, MeasurementNoise
from ddmr.model.plant import N_MEASURED, N_STATE, ODO
from ddmr.sim.engine import measured


def _measure(s, k, noise, cpr, counts, period, pn, pc, out):
    """The measurement into ``out``, the counts into ``counts``, from :func:`measured`."""
    m = measured(s, k, noise, cpr, counts[0], counts[1], period, pn, pc)
    out[:] = m[:len(out)]
    counts[:] = m[len(out):]


CTRL = make_controller("pid", "tuned")


def test_payload_offset_moves_centre_of_mass_and_inertia_about_c():
    # Independent of the formula in with_payload: a point mass m_p at distance d + δ ahead of C
    # adds m_p (d + δ) to the first moment about C and m_p (d + δ)² to the inertia about C.
    r = RobotParams()
    m_p, delta = 0.8, 0.07
    loaded = r.with_payload(m_p, delta)
    assert loaded.chassis_mass_kg * loaded.com_offset_m == pytest.approx(
        r.chassis_mass_kg * r.com_offset_m + m_p * (r.com_offset_m + delta), rel=1e-12)
    assert loaded.yaw_inertia_kgm2 == pytest.approx(
        r.yaw_inertia_kgm2 + m_p * (r.com_offset_m + delta) ** 2, rel=1e-12)


def test_two_payload_events_step_the_mass():
    d = Disturbances(payloads=(Payload(mass_kg=0.5, time_s=3.0), Payload(mass_kg=0.2, time_s=1.0)))
    res = simulate(Plant(), CTRL, SineThenLine(), duration_s=4.0, disturbances=d)
    m = res["mass"]
    assert m[999] == 0.75 and m[1000] == pytest.approx(0.95) and m[2999] == pytest.approx(0.95)
    assert m[3000] == pytest.approx(1.45)
    # the logged voltages, replayed open loop, give the same states: the log is what was applied
    t = res.t_s
    u = np.stack([res["u_R"], res["u_L"]], axis=1)
    states = replay(Plant(), t, u, payload=None, max_step_s=2.5e-4)
    assert np.max(np.abs(states[:1000, 3] - res["v"][:1000])) < 1e-9


def test_noise_is_seeded_and_zero_noise_changes_nothing():
    base = simulate(Plant(), CTRL, SineThenLine(), duration_s=2.0)
    zero = simulate(Plant(), CTRL, SineThenLine(), duration_s=2.0,
                    disturbances=Disturbances(noise=MeasurementNoise(seed=3)))
    assert all(np.array_equal(base[k], zero[k], equal_nan=True) for k in base.signals)
    noisy = dict(noise=MeasurementNoise(x_m=0.01, y_m=0.01, theta_rad=0.01, v_m_s=0.01, seed=1))
    a = simulate(Plant(), CTRL, SineThenLine(), duration_s=2.0, disturbances=Disturbances(**noisy))
    b = simulate(Plant(), CTRL, SineThenLine(), duration_s=2.0, disturbances=Disturbances(**noisy))
    c = simulate(Plant(), CTRL, SineThenLine(), duration_s=2.0, disturbances=Disturbances(
        noise=MeasurementNoise(x_m=0.01, y_m=0.01, theta_rad=0.01, v_m_s=0.01, seed=2)))
    assert np.array_equal(a["x"], b["x"])
    assert not np.array_equal(a["x"], c["x"])
    # the controller acts on the noisy pose: e_x (from the measurement) differs from truth
    assert np.std(a["e_x"] - base["e_x"]) > 1e-3


def test_encoder_measurement_is_count_differences():
    # wheel angles (odo ± L θ)/R; 1000 counts/rev; state moved by known counts since last sample
    pn = Plant().consts()
    step = 2 * math.pi / 1000
    s = np.zeros(N_STATE)
    noise = np.zeros(5)            # this sample's noise row
    counts = np.zeros(2)
    out = np.empty(N_MEASURED)
    _measure(s, 0, noise, 1000, counts, 1e-3, pn, pn, out)
    s[ODO] = 7.3 * step * pn.R    # both wheels turned 7.3 counts: 7 whole counts seen
    s[3] = 123.0                  # the true speed is ignored by an encoder
    _measure(s, 1, noise, 1000, counts, 1e-3, pn, pn, out)
    assert out[3] == pytest.approx(7 * step / 1e-3 * pn.R, rel=1e-12)
    assert out[4] == 0.0


def test_fine_encoder_tracks_like_truth_and_coarse_one_worse():
    base = simulate(Plant(), CTRL, SineThenLine(), duration_s=10.0)
    fine = simulate(Plant(), CTRL, SineThenLine(), duration_s=10.0,
                    disturbances=Disturbances(encoder_counts_per_rev=2 ** 22))
    coarse = simulate(Plant(), CTRL, SineThenLine(), duration_s=10.0,
                      disturbances=Disturbances(encoder_counts_per_rev=64))
    late = base.t_s > 8.0
    err = {k: r["position_error"][late].max() for k, r in (("b", base), ("f", fine), ("c", coarse))}
    assert abs(err["f"] - err["b"]) < 0.1 * err["b"]
    assert err["c"] > err["b"]


def test_delay_holds_zero_then_applies_commands():
    d = simulate(Plant(), CTRL, Line(), duration_s=0.5, disturbances=Disturbances(delay_samples=5))
    assert np.all(d["u_R"][:5] == 0.0) and np.all(d["u_L"][:5] == 0.0)
    assert d["u_R"][5] != 0.0
    # one sample of delay = the same first command, applied one sample later
    d1 = simulate(Plant(), CTRL, Line(), duration_s=0.01, disturbances=Disturbances(delay_samples=1))
    d0 = simulate(Plant(), CTRL, Line(), duration_s=0.01)
    assert d1["u_R"][1] == d0["u_R"][0]


def test_command_limits_hold():
    lim = CommandLimits(linear_x_max_velocity=1.2, linear_x_max_acceleration=2.0,
                        angular_z_max_velocity=3.0, angular_z_max_acceleration=20.0)
    r = simulate(Plant(), make_controller("smc", "tuned"), SineThenLine(), duration_s=10.0,
                 disturbances=Disturbances(limits=lim))
    assert r.ok
    tol = 1e-12
    assert np.max(np.abs(r["v_c"])) <= 1.2 + tol and np.max(np.abs(r["omega_c"])) <= 3.0 + tol
    assert np.max(np.abs(np.diff(r["v_c"]))) <= 2.0e-3 + 1e-9
    assert np.max(np.abs(np.diff(r["omega_c"]))) <= 20.0e-3 + 1e-9
    assert np.max(np.abs(np.diff(r["v_c"]))) >= 2.0e-3 - 1e-9        # the limit was active
    r = simulate(Plant(), make_controller("smc", "tuned"), SineThenLine(), duration_s=10.0,
                 disturbances=Disturbances(limits=CommandLimits(wheel_max_velocity=15.0)))
    p = RobotParams()
    wheel = np.maximum(np.abs(r["v_c"] + p.half_track_m * r["omega_c"]),
                       np.abs(r["v_c"] - p.half_track_m * r["omega_c"])) / p.wheel_radius_m
    assert np.max(wheel) <= 15.0 + 1e-9


def test_sampled_only_disturbances_are_refused_in_continuous_mode():
    with pytest.raises(ValueError, match="delay_samples"):
        simulate(Plant(), CTRL, Line(), duration_s=0.1, mode="continuous",
                 disturbances=Disturbances(delay_samples=1))


@pytest.mark.parametrize("kwargs, match", [
    (dict(encoder_counts_per_rev=0), "encoder_counts_per_rev"),
    (dict(delay_samples=-1), "delay_samples"),
    (dict(payloads=(1.0,)), "payloads"),
])
def test_bad_disturbances(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        Disturbances(**kwargs)
    with pytest.raises(ValueError, match="linear_x_max_velocity"):
        CommandLimits(linear_x_max_velocity=-1.0)
    with pytest.raises(ValueError, match="x_m"):
        MeasurementNoise(x_m=math.nan)
    assert MotorParams()  # defaults stay valid
