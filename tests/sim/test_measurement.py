"""What is measured and what is true (issue 10, items 2 and 8)."""

import math

import numpy as np
import pytest

from ddmr.analysis.metrics import run_metrics
from ddmr.model.plant import N_MEASURED, N_STATE, ODO, Plant, RobotParams
from ddmr.scenario import build, validate_data
from ddmr.sim.engine import measured


def _measure(s, k, noise, cpr, counts, period, pn, pc, out):
    """The measurement into ``out``, the counts into ``counts``, from :func:`measured`."""
    m = measured(s, k, noise, cpr, counts[0], counts[1], period, pn, pc)
    out[:] = m[:len(out)]
    counts[:] = m[len(out):]


def _errors(r):
    """The robot-frame errors of the TRUE pose, recomputed from the logged pose and reference."""
    dx, dy = r["x_r"] - r["x"], r["y_r"] - r["y"]
    c, s = np.cos(r["theta"]), np.sin(r["theta"])
    eth = np.angle(np.exp(1j * (r["theta_r"] - r["theta"])))
    return c * dx + s * dy, -s * dx + c * dy, eth


def _run(**sections):
    doc = {"simulation": {"duration_s": 8.0}, "controller": {"pid": {"kp": 20.0, "ki": 65.0, "kd": 0.05}},
           **sections}
    spec = build(validate_data(doc))
    return spec.simulate()


def test_errors_and_their_metrics_are_of_the_true_pose():
    line = {"kind": "line", "speed_m_s": 0.5}
    clean = _run(trajectory=line)
    noisy = _run(trajectory=line, disturbances={"noise": {"x_m": 0.002, "y_m": 0.002, "seed": 3}})
    for r in (clean, noisy):
        for got, want in zip((r["e_x"], r["e_y"], r["e_theta"]), _errors(r)):
            assert np.allclose(got, want, rtol=0, atol=1e-12)
    # without noise the controller saw the truth, bit for bit
    for name in ("e_x", "e_y", "e_theta"):
        assert np.array_equal(clean[name], clean[f"{name}_measured"])
    # with 2 mm of pose noise what it saw is the truth plus about that noise
    seen = noisy["e_y_measured"] - noisy["e_y"]
    assert 0.0015 < np.std(seen) < 0.0025
    m_clean, m_noisy = run_metrics(clean), run_metrics(noisy)
    # once tracking, the true error is far below what the controller saw through the noise
    late = noisy.t_s > 4.0
    rms = lambda e: float(np.sqrt(np.mean(e[late] ** 2)))  # noqa: E731
    assert rms(noisy["e_y"]) < 0.5 * rms(noisy["e_y_measured"]) and rms(noisy["e_y_measured"]) > 0.0015
    assert m_noisy["e_y_rms"] == pytest.approx(np.sqrt(np.mean(noisy["e_y"] ** 2)), rel=1e-12)
    assert m_clean["e_y_rms"] == pytest.approx(np.sqrt(np.mean(clean["e_y"] ** 2)), rel=1e-12)


def test_encoder_counts_come_from_the_real_wheels():
    # the real wheel is 5 % larger than the controller believes: the same distance turns it
    # less, so the encoder, converted with the believed radius, reads 1/1.05 of the speed
    nominal = Plant().consts()
    real = Plant(robot=RobotParams(wheel_radius_m=0.105)).consts()
    period, cpr = 1e-3, 2 ** 24
    s, counts, out = np.zeros(N_STATE), np.zeros(2), np.empty(N_MEASURED)
    _measure(s, 0, np.zeros(5), cpr, counts, period, nominal, real, out)
    s[ODO] = 0.5 * period                      # 0.5 m/s for one period, straight
    _measure(s, 1, np.zeros(5), cpr, counts, period, nominal, real, out)
    step = 2 * math.pi / cpr
    assert abs(out[3] - 0.5 / 1.05) <= nominal.R * step / period      # within one count
    # with the believed geometry also for the real wheel (the old code) it would read 0.5
    s2, counts2 = np.zeros(N_STATE), np.zeros(2)
    _measure(s2, 0, np.zeros(5), cpr, counts2, period, nominal, nominal, out)
    s2[ODO] = 0.5 * period
    _measure(s2, 1, np.zeros(5), cpr, counts2, period, nominal, nominal, out)
    assert abs(out[3] - 0.5) <= nominal.R * step / period


def test_a_larger_real_wheel_shows_through_the_encoders_in_closed_loop():
    # PID with an integrator holds the MEASURED speed at v_c, so the true speed is 5 % higher;
    # KBBC's position feedback (x, y measured directly) then settles the along-track error at
    # e_x = (v_c − v_r)/k1 with v_c = v_r/1.05: the robot leads by v_r (1 − 1/1.05) / k1.
    doc = dict(trajectory={"kind": "line", "speed_m_s": 0.5},
               disturbances={"encoder": {"counts_per_rev": 2 ** 20}, "mismatch": {"wheel_radius_m": 1.05}},
               simulation={"duration_s": 20.0})
    r = _run(**doc)
    late = r.t_s > 15.0
    k1 = 1.5
    assert np.mean(r["e_x"][late]) == pytest.approx(-0.5 * (1 - 1 / 1.05) / k1, rel=0.05)
    without = _run(**{**doc, "disturbances": {"encoder": {"counts_per_rev": 2 ** 20}}})
    assert abs(np.mean(without["e_x"][without.t_s > 15.0])) < 1e-3
