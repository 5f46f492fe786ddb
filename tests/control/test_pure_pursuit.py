"""Pure pursuit (``tracking = "pure_pursuit"``), against what ddmr does not compute itself:

* the look-ahead point, against the point of a circle (and of a line) a given arc ahead,
  in closed form from the circle's centre;
* the geometric law: the commanded curvature ω_c / v_c is 2 sin α / L, with α and L the
  bearing and the distance of that point from the robot, computed here;
* tracking a circle with perfect velocity tracking (the unicycle integrated with scipy's
  solve_ivp): a robot on the circle stays on it however far it lags (every chord from a
  point of a circle has curvature 1/ρ), and its lag Δs obeys d(Δs)/dt = −k_x ρ sin(Δs/ρ),
  whose solution is tan(Δs/2ρ) = tan(Δs₀/2ρ) e^(−k_x t): the bound derived for the test;
* the closed loop through ddmr tracks the paper's path with the default look-ahead.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ddmr.analysis.metrics import run_metrics
from ddmr.control.dispatch import tracking_law
from ddmr.control.protocol import kernel_tracking_consts
from ddmr.control.pure_pursuit import PurePursuit, _pp_law, carrot
from ddmr.scenario import build, validate_data

RHO, V_R = 1.5, 0.6           # the circle's radius [m] and the reference speed [m/s]
OMEGA = V_R / RHO


def _circle_ref(t, direction=1.0):
    """The reference on the circle of radius RHO about the origin, counter-clockwise
    (direction 1) or clockwise (-1): (x_r, y_r, θ_r, v_r, ω_r, 0, 0)."""
    phi = direction * OMEGA * t
    return (RHO * math.cos(phi), RHO * math.sin(phi), phi + direction * math.pi / 2, V_R, direction * OMEGA, 0.0, 0.0)


@pytest.mark.parametrize("direction", [1.0, -1.0])
@pytest.mark.parametrize("lookahead", [0.01, 0.3, 2.0])
def test_the_lookahead_point_is_the_circle_point_that_arc_ahead(direction, lookahead):
    for t in (0.0, 1.3, 7.9):
        ref = _circle_ref(t, direction)
        phi = direction * (OMEGA * t + lookahead / RHO)
        x_c, y_c = carrot(ref, lookahead)
        assert math.hypot(x_c - RHO * math.cos(phi), y_c - RHO * math.sin(phi)) < 1e-12


def test_on_a_line_the_lookahead_point_is_straight_ahead():
    for th in (0.0, 0.7, -2.9):
        ref = (1.0, -2.0, th, 0.5, 0.0, 0.0, 0.0)
        x_c, y_c = carrot(ref, 0.4)
        assert math.hypot(x_c - (1.0 + 0.4 * math.cos(th)), y_c - (-2.0 + 0.4 * math.sin(th))) < 1e-15
    # an arc so gentle that the series branch computes it: still on the arc to rounding
    ref = (0.0, 0.0, 0.3, 0.5, 1e-7, 0.0, 0.0)
    kappa = 1e-7 / 0.5
    exact = (math.sin(0.3 + kappa * 0.4) - math.sin(0.3)) / kappa, -(math.cos(0.3 + kappa * 0.4) - math.cos(0.3)) / kappa
    assert np.allclose(carrot(ref, 0.4), exact, rtol=0, atol=1e-9)


@pytest.mark.parametrize("law", [PurePursuit(), PurePursuit(lookahead_m=0.5, lookahead_time_s=0.4, k_x=0.0)])
def test_the_commanded_curvature_is_two_sin_alpha_over_l(law):
    rng = np.random.default_rng(3)
    c = law.kernel_consts(None)
    for _ in range(50):
        ref = _circle_ref(rng.uniform(0, 10), rng.choice([1.0, -1.0]))
        pose = (ref[0] + rng.normal(0, 0.2), ref[1] + rng.normal(0, 0.2), ref[2] + rng.normal(0, 0.5))
        out = _pp_law(c, (*pose, 0.0, 0.0, 0.0, 0.0, 0.0), ref)
        x_c, y_c = carrot(ref, law.lookahead_m + law.lookahead_time_s * V_R)
        dist = math.hypot(x_c - pose[0], y_c - pose[1])
        alpha = math.atan2(y_c - pose[1], x_c - pose[0]) - pose[2]
        v_c, w_c = out[3], out[4]
        e_x = out[0]
        assert v_c == pytest.approx(V_R + law.k_x * e_x, abs=1e-15)
        assert w_c / v_c == pytest.approx(2.0 * math.sin(alpha) / dist, rel=1e-12, abs=1e-12)
        # the registry's dispatch gives the same numbers
        assert tracking_law(kernel_tracking_consts(law, None), (*pose, 0.0, 0.0, 0.0, 0.0, 0.0), ref) == pytest.approx(out, nan_ok=True)


def _closed_loop(law, pose0, t_end):
    """The unicycle with v = v_c, ω = ω_c of the law, on the circle reference."""
    c = law.kernel_consts(None)

    def rates(t, z):
        out = _pp_law(c, (z[0], z[1], z[2], 0.0, 0.0, 0.0, 0.0, 0.0), _circle_ref(t))
        return [out[3] * math.cos(z[2]), out[3] * math.sin(z[2]), out[4]]

    return solve_ivp(rates, (0.0, t_end), pose0, method="DOP853", rtol=1e-11, atol=1e-12, dense_output=True)


@pytest.mark.parametrize("lag_m", [0.05, 0.6, -0.3])
def test_a_robot_on_the_circle_stays_on_it_and_its_lag_decays_as_derived(lag_m):
    law = PurePursuit(lookahead_m=0.3, k_x=1.2)
    phi0 = -lag_m / RHO                     # behind the reference by lag_m of arc (ahead if < 0)
    sol = _closed_loop(law, [RHO * math.cos(phi0), RHO * math.sin(phi0), phi0 + math.pi / 2], 6.0)
    t = np.linspace(0.0, 6.0, 61)
    x, y, _ = sol.sol(t)
    assert np.abs(np.hypot(x, y) - RHO).max() < 1e-8
    lag = RHO * (OMEGA * t - np.unwrap(np.arctan2(y, x)))
    want = 2 * RHO * np.arctan(np.tan(lag_m / (2 * RHO)) * np.exp(-law.k_x * t))
    assert np.abs(lag - want).max() < 1e-8


@pytest.mark.parametrize("offset_m", [0.2, -0.2])
def test_from_off_the_circle_it_converges_onto_it(offset_m):
    sol = _closed_loop(PurePursuit(), [RHO + offset_m, 0.0, math.pi / 2 + 0.3], 15.0)
    x, y, _ = sol.sol(15.0)
    ref = _circle_ref(15.0)
    assert math.hypot(x - ref[0], y - ref[1]) < 1e-6


@pytest.mark.parametrize(("loop", "section"), [
    ("pid", {"kp": 20.0, "ki": 65.0, "kd": 0.05}),
    ("smc", {"alpha_v": 100.0, "alpha_w": 100.0, "boundary_layer_v": 1.0, "boundary_layer_w": 1.0}),
    ("sta", {})])
def test_it_tracks_the_papers_path_at_1khz(loop, section):
    # the look-ahead point on the sinusoid's osculating circle is an approximation; with the
    # along-track term the error after 10 s (on the line) is below a count of a 600-count
    # encoder, 2π R / 600 = 1.05 mm (measured 0.09 mm at most)
    spec = build(validate_data({"controller": {"tracking": "pure_pursuit", "velocity_loop": loop, loop: section},
                                "simulation": {"mode": "sampled", "duration_s": 20.0}}))
    r = spec.simulate()
    m = run_metrics(r, spec.metrics)
    assert r.ok and m["max_position_error_late_m"] < 1.05e-3
