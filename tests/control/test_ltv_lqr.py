"""LTV-LQR tracking law (``tracking = "ltv_lqr"``).

Each layer against something ddmr's code does not compute itself:

* the closed-form gains against ``scipy.linalg.solve_continuous_are`` on the error dynamics
  linearised about the reference, A = [[0, 0, 0], [0, 0, v_r], [0, 0, 0]], B = [[1, 0],
  [0, 0], [0, 1]], Bryson's Q = diag(1/q²), R = diag(1/r²), K = R⁻¹ Bᵀ P, at speeds forwards
  and backwards, with WPILib's weights and others;
* the compiled law's commands and its cost-to-go ½ eᵀ P e against that K and P;
* the commands' time derivatives against a finite difference of the commands along an exact
  motion of the robot and of the reference (the paper's sine, forwards and backwards: its
  speed varies, so the scheduled gain's rate is exercised);
* the closed-loop linearised error dynamics A − B K are Hurwitz;
* the closed loop through ddmr (dynamic model, DC motors, a velocity loop, 1 kHz sampled)
  tracks the paper's path with the default weights.
"""

import math

import numpy as np
import pytest
from scipy.linalg import solve_continuous_are

from ddmr.analysis.metrics import run_metrics
from ddmr.control.ltv_lqr import LTVLQR, _lqr_law, lqr_gains
from ddmr.control.dispatch import tracking_law
from ddmr.control.protocol import TRACKING_REGISTRY, kernel_tracking_consts
from ddmr.scenario import build, validate_data

LAWS = {
    "wpilib": LTVLQR(),
    "tight-y": LTVLQR(x_tolerance_m=0.2, y_tolerance_m=0.03, theta_tolerance_rad=0.5, v_effort_m_s=3.0,
                      omega_effort_rad_s=0.7),
    "loose": LTVLQR(x_tolerance_m=0.01, y_tolerance_m=1.0, theta_tolerance_rad=0.1, v_effort_m_s=0.2,
                    omega_effort_rad_s=5.0),
}
# reference speeds [m/s]: backwards, slow either way, the paper's 1 and √2, fast
SPEEDS = [-2.0, -0.3, -0.01, 0.01, 0.05, 1.0, math.sqrt(2.0), 3.0]


def _state(x, y, theta, v=0.0, w=0.0):
    return (float(x), float(y), float(theta), float(v), float(w), 0.0, 0.0, 0.0)


def scipy_lqr(law, v_r):
    """(K, P, A, B) of the continuous LQR of the linearised error dynamics, by scipy."""
    A = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, v_r], [0.0, 0.0, 0.0]])
    B = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])
    Q = np.diag([1.0 / law.x_tolerance_m ** 2, 1.0 / law.y_tolerance_m ** 2, 1.0 / law.theta_tolerance_rad ** 2])
    R = np.diag([1.0 / law.v_effort_m_s ** 2, 1.0 / law.omega_effort_rad_s ** 2])
    P = solve_continuous_are(A, B, Q, R)
    K = np.linalg.solve(R, B.T @ P)
    return K, P, A, B


def _close(a, b, rel):
    """|a − b| <= rel · max|b| elementwise (the structural zeros of K and P come out of
    scipy at rounding level, relative to the largest entry)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.all(np.abs(a - b) <= rel * np.max(np.abs(b)))


# ------------------------------------------------------------ the gains ------------------

@pytest.mark.parametrize("v_r", SPEEDS)
@pytest.mark.parametrize("name", list(LAWS))
def test_gains_are_the_riccati_solution(name, v_r):
    """``lqr_gains`` = the first row's k_x and the second row's (k_y, k_θ) of scipy's K, and
    the other entries of scipy's K vanish (the e_x channel decouples). scipy's Schur-based
    solution is accurate to ~1e-13 of its entries here (measured 3.8e-14 of the largest gain;
    the weights spread over at most 1e4); asserted 1e-9."""
    law = LAWS[name]
    K, P, A, B = scipy_lqr(law, v_r)
    k_x, k_y, k_th = lqr_gains(law, v_r)
    assert _close([[k_x, 0.0, 0.0], [0.0, k_y, k_th]], K, 1e-9), (K, (k_x, k_y, k_th))
    # and the Riccati equation itself holds with the closed-form gain (P from scipy)
    Q = np.diag([1.0 / law.x_tolerance_m ** 2, 1.0 / law.y_tolerance_m ** 2, 1.0 / law.theta_tolerance_rad ** 2])
    Rinv = np.diag([law.v_effort_m_s ** 2, law.omega_effort_rad_s ** 2])
    residual = A.T @ P + P @ A - P @ B @ Rinv @ B.T @ P + Q
    assert np.max(np.abs(residual)) <= 1e-9 * np.max(np.abs(Q))


def test_gains_at_rest():
    """At v_r = 0 the lateral error is not controllable: scipy finds no stabilising solution
    and the closed form gives k_y = 0 (the docstring), k_θ = r_ω/q_θ (the (e_θ) integrator
    alone), k_x = r_v/q_x."""
    law = LAWS["tight-y"]
    with pytest.raises((np.linalg.LinAlgError, ValueError)):
        scipy_lqr(law, 0.0)
    assert lqr_gains(law, 0.0) == pytest.approx(
        (law.v_effort_m_s / law.x_tolerance_m, 0.0, law.omega_effort_rad_s / law.theta_tolerance_rad), rel=1e-15)


@pytest.mark.parametrize("v_r", SPEEDS)
@pytest.mark.parametrize("name", list(LAWS))
def test_closed_loop_error_dynamics_are_hurwitz(name, v_r):
    """The linearised closed loop ė = (A − B K) e with the law's own gains: every eigenvalue
    has a negative real part, and they are those of scipy's K. Its characteristic polynomial
    is (s + k_x)(s² + k_θ s + v_r k_y): Hurwitz iff k_x, k_θ, v_r k_y > 0."""
    law = LAWS[name]
    K_scipy, P, A, B = scipy_lqr(law, v_r)
    k_x, k_y, k_th = lqr_gains(law, v_r)
    K = np.array([[k_x, 0.0, 0.0], [0.0, k_y, k_th]])
    eig = np.linalg.eigvals(A - B @ K)
    assert np.all(eig.real < 0.0), eig
    assert k_x > 0.0 and k_th > 0.0 and v_r * k_y > 0.0
    want = np.linalg.eigvals(A - B @ K_scipy)
    assert np.sort_complex(eig) == pytest.approx(np.sort_complex(want), rel=1e-6, abs=1e-9)


# ------------------------------------------------------------ the linearisation ---------

def _errors(pose, ref_pose):
    """Robot-frame error, reference minus robot, and the wrapped heading error (SPEC §3.1)."""
    x, y, th = pose
    dx, dy = ref_pose[0] - x, ref_pose[1] - y
    return np.array([math.cos(th) * dx + math.sin(th) * dy, -math.sin(th) * dx + math.cos(th) * dy,
                     math.atan2(math.sin(ref_pose[2] - th), math.cos(ref_pose[2] - th))])


@pytest.mark.parametrize("v_r", [-1.5, 0.5, 1.0])
def test_linearisation(v_r, derivatives):
    """Which sign the LQR's input has: the robot at a small error e from a reference on a
    straight line (ω_r = 0: the law's A leaves the ω_r coupling out, as WPILib's does), driving
    at (v_r + δv, δω). The rate of e, by a finite difference of the pose error along both exact
    motions, is A e − B δu to first order, so x = −e obeys ẋ = A x + B δu, the system scipy's
    LQR is solved for. |e|, |δu| ~ 1e-4: the second-order remainder ~ 1e-8, against linear
    terms ~ 1e-4 (asserted 1e-3 of them; with +B δu the rate would be off by 2 |δu|)."""
    rng = np.random.default_rng(7)
    _, _, A, B = scipy_lqr(LAWS["wpilib"], v_r)
    for _ in range(5):
        e0 = rng.uniform(-1e-4, 1e-4, 3)
        du = rng.uniform(-1e-4, 1e-4, 2)
        th0 = 0.3
        # the robot pose that sees e0 against the reference pose (0, 0, th0) at t = 0
        th = th0 - e0[2]
        pose0 = (-(math.cos(th) * e0[0] - math.sin(th) * e0[1]), -(math.sin(th) * e0[0] + math.cos(th) * e0[1]), th)

        def e(t, pose0=pose0, du=du):
            ref = (v_r * math.cos(th0) * t, v_r * math.sin(th0) * t, th0)
            v, w = v_r + du[0], du[1]
            return _errors(derivatives.arc(pose0, v, w, t), ref)

        assert e(0.0) == pytest.approx(e0, abs=1e-15)
        rate = np.array([derivatives.d4(lambda t, j=j: e(t)[j], 0.0, 1e-3) for j in range(3)])
        want = A @ e0 - B @ du
        assert rate == pytest.approx(want, abs=1e-3 * np.max(np.abs(want)))
        assert np.max(np.abs(rate - (A @ e0 + B @ du))) > 0.5 * np.max(np.abs(du))


# ------------------------------------------------------------ the compiled law -----------

# robot-frame errors (e_x, e_y, e_θ) [m, m, rad]
ERRORS = [(0.0, 0.0, 0.0), (0.1, -0.05, 0.0), (-0.02, 0.3, 1e-9), (0.05, 0.01, -0.3), (0.2, 0.1, 1.2),
          (-0.3, -0.4, -2.8)]


def _placed(e, theta=5.0, x=1.3, y=-0.7):
    """A robot pose and a reference pose at robot-frame error ``e`` (θ_r = θ + e_θ − 2π, so
    that the law's wrap is exercised)."""
    e_x, e_y, e_th = e
    xr = x + math.cos(theta) * e_x - math.sin(theta) * e_y
    yr = y + math.sin(theta) * e_x + math.cos(theta) * e_y
    return (x, y, theta), (xr, yr, theta + e_th - 2.0 * math.pi)


@pytest.mark.parametrize("v_r", [v for v in SPEEDS if abs(v) >= 0.05])
@pytest.mark.parametrize("name", list(LAWS))
def test_law_is_the_lqr_with_scipys_gain(name, v_r):
    """v_c = v_r + k_x e_x, ω_c = ω_r + k_y e_y + k_θ e_θ with scipy's K, and the returned V
    is the LQR's cost-to-go ½ eᵀ P e with scipy's P: the LQR acts on x = robot − reference =
    −e, whose linearised dynamics are ẋ = A x + B δu (test_linearisation below), so
    δu = −K x = K e. The errors are placed in the robot frame (their rounding: ~1e-15 m).
    Gains up to 50 (k_θ of "loose") on errors < 3: asserted 1e-9 of the largest term."""
    law = LAWS[name]
    c = law.kernel_consts(None)
    K, P, _, _ = scipy_lqr(law, v_r)
    w_r = 0.4
    for e in ERRORS:
        pose, ref_pose = _placed(e)
        got = _lqr_law(c, _state(*pose), (*ref_pose, v_r, w_r, 0.2, -0.1))
        assert got[:3] == pytest.approx(e, abs=1e-14)
        e_arr = np.array(got[:3])                        # the errors the law saw
        du = -K @ (-e_arr)                              # δu = −K x, x = −e
        scale = np.max(np.abs(K)) * np.max(np.abs(e_arr)) + 1.0
        assert got[3] == pytest.approx(v_r + du[0], abs=1e-9 * scale)
        assert got[4] == pytest.approx(w_r + du[1], abs=1e-9 * scale)
        cost = 0.5 * e_arr @ P @ e_arr
        assert got[7] == pytest.approx(cost, rel=1e-9, abs=1e-12 * np.max(np.abs(P)))


def test_cost_to_go_is_undefined_at_rest():
    """At v_r = 0 there is no Riccati solution (above): the law reports V = NaN."""
    c = LAWS["wpilib"].kernel_consts(None)
    pose, ref_pose = _placed((0.1, 0.1, 0.1))
    got = _lqr_law(c, _state(*pose), (*ref_pose, 0.0, 0.3, 0.0, 0.0))
    assert math.isnan(got[7]) and all(math.isfinite(g) for g in got[:7])


def test_registered_and_dispatched():
    assert TRACKING_REGISTRY["ltv_lqr"] is LTVLQR and LTVLQR.section_key() == "ltv_lqr"
    law = LAWS["tight-y"]
    s, ref = _state(0.1, 0.2, 0.3, 1.0, 0.2), (0.5, 0.1, -0.2, 1.2, 0.4, 0.1, -0.3)
    assert tracking_law(kernel_tracking_consts(law, None), s, ref) == _lqr_law(law.kernel_consts(None), s, ref)


# ------------------------------------------------------------ the derivatives ------------

@pytest.mark.parametrize("backwards", [False, True], ids=["forwards", "backwards"])
@pytest.mark.parametrize("name", list(LAWS))
def test_command_derivatives_are_exact(name, backwards, derivatives):
    """v̇_c, ω̇_c returned at (pose(t), ref(t)) against the 4th-order central difference of
    v_c, ω_c along the robot's exact arc at its measured (v, ω) and the closed-form
    reference. h = 1e-3: truncation ~ h⁴/30 |f⁽⁵⁾| ~ 3e-14 |f⁽⁵⁾|, rounding ~ 1e-16 |f|/h;
    gains up to 50 (k_θ of "loose"). Asserted 1e-8 absolute (measured at most 8.4e-11); the
    scheduled gain's term, k_θ'(v_r) v̇_r e_θ, is at least 1.7e-3 where e_θ ≠ 0 here (leaving
    it out would fail)."""
    c = LAWS[name].kernel_consts(None)
    for now, d_vc, d_wc, _, _ in derivatives.motions(lambda pose, v, w, ref: _lqr_law(c, _state(*pose, v, w), ref), backwards):
        assert abs(now[2]) < 2.0
        assert d_vc == pytest.approx(now[5], abs=1e-8)
        assert d_wc == pytest.approx(now[6], abs=1e-8)


# ------------------------------------------------------------ through ddmr ---------------

TUNED_PID = {"pid": {"kp": 20.0, "ki": 65.0, "kd": 0.05}}
ENCODER_COUNT_M = 2 * math.pi * 0.10 / 600      # one count of a 600-count encoder on R = 0.1 m


@pytest.mark.parametrize("loop", ["smc", "sta", "pid"])
def test_tracks_the_paper_path_at_1khz(loop):
    """The paper's robot (dynamic model, the assumed DC motors) and path, WPILib's default
    weights and the loop's defaults (PID: the tuned 20, 65, 0.05; the paper's gains are
    unstable sampled, docs/gains.md), 1 kHz sampled, 20 s. After 10 s the position error stays
    below one count of a 600-count wheel encoder, 1.05 mm. Measured: 0.22 mm (smc), 5.5 µm
    (sta), 13 µm (pid)."""
    spec = build(validate_data({"controller": {"tracking": "ltv_lqr", "velocity_loop": loop,
                                               **(TUNED_PID if loop == "pid" else {})},
                                "simulation": {"mode": "sampled", "duration_s": 20.0}}))
    r = spec.simulate()
    m = run_metrics(r, spec.metrics)
    assert r.ok and r.meta["plant"].is_dc
    assert m["max_position_error_late_m"] < ENCODER_COUNT_M, m["max_position_error_late_m"]
    assert r["x"][-1] == pytest.approx(20.0, abs=0.01)
