"""Ramsete tracking law (``tracking = "ramsete"``).

Each layer against something ddmr's code does not compute itself:

* the compiled law against WPILib's published formula, written out here in plain Python
  from its documentation (``RamseteController``), on error states that include e_θ = 0 and
  e_θ on either side of the law's series branch of sinc;
* the commands' time derivatives (the velocity loop's feed-forward) against a finite
  difference of the commands along an exact motion of the robot (constant-velocity arcs, in
  closed form) and of the reference (the paper's sine, in closed form, driven forwards and
  backwards);
* the module docstring's Lyapunov property: with perfect velocity tracking (the unicycle
  integrated here with scipy's ``solve_ivp``) V decreases monotonically, V̇ is the stated
  −k e_x² − (k/b) e_θ², and the error converges, from several initial poses on a circle
  driven forwards and backwards;
* the closed loop through ddmr (dynamic model, DC motors, a velocity loop, 1 kHz sampled)
  tracks the paper's path with the default gains.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ddmr.analysis.metrics import run_metrics
from ddmr.control.dispatch import tracking_law
from ddmr.control.protocol import TRACKING_REGISTRY, kernel_tracking_consts
from ddmr.control.ramsete import Ramsete, _ramsete_law
from ddmr.scenario import build, validate_data

GAINS = {"default": Ramsete(), "wpilib": Ramsete(b=2.0, zeta=0.7), "other": Ramsete(b=5.0, zeta=0.3)}


def _state(x, y, theta):
    """The measured state the law reads (x, y, θ, v, ω, i_R, i_L, odo); the commands do not
    depend on v, ω (only their derivatives do)."""
    return (float(x), float(y), float(theta), 0.0, 0.0, 0.0, 0.0, 0.0)


# ------------------------------------------------------------ the published formula ------

def _errors(pose, ref):
    """Robot-frame error of the pose against the reference, and the heading error wrapped
    into (−π, π] (SPEC §3.1), by hand."""
    x, y, th = pose
    dx, dy = ref[0] - x, ref[1] - y
    e_x = math.cos(th) * dx + math.sin(th) * dy
    e_y = -math.sin(th) * dx + math.cos(th) * dy
    e_th = math.atan2(math.sin(ref[2] - th), math.cos(ref[2] - th))
    return e_x, e_y, e_th


def _wpilib(e_x, e_y, e_th, v_r, w_r, b, zeta):
    """WPILib's RamseteController.calculate (its documentation, and T. Veness, "Controls
    Engineering in the FIRST Robotics Competition", which it cites): k = 2ζ √(ω_r² + b v_r²),
    v = v_r cos e_θ + k e_x, ω = ω_r + k e_θ + b v_r sinc(e_θ) e_y."""
    k = 2.0 * zeta * math.sqrt(w_r ** 2 + b * v_r ** 2)
    sinc = 1.0 if e_th == 0.0 else math.sin(e_th) / e_th
    return v_r * math.cos(e_th) + k * e_x, w_r + k * e_th + b * v_r * sinc * e_y


# (e_x, e_y, e_θ) [m, m, rad]: e_θ = 0 exactly, tiny, either side of the series branch at
# 1e-4, moderate, large, and near π
ERRORS = [(0.1, -0.05, 0.0), (0.0, 0.0, 0.0), (-0.02, 0.3, 1e-12), (0.05, 0.01, -3e-7),
          (0.01, -0.2, 9.9e-5), (0.01, -0.2, -1.01e-4), (0.2, 0.1, 0.4), (-0.3, -0.4, -1.2),
          (0.5, 0.5, 3.0)]
# (v_r, ω_r): the paper's sine's extremes, reversing, turning on the spot, at rest
REFS = [(1.0, 0.0), (math.sqrt(2.0), -0.5), (-0.8, 0.3), (0.0, 1.0), (0.0, 0.0)]


@pytest.mark.parametrize("gains", list(GAINS))
@pytest.mark.parametrize("err", ERRORS, ids=[f"eth={e[2]:g}" for e in ERRORS])
def test_law_matches_the_published_formula(err, gains):
    """The pose is placed so that the reference is at the given robot-frame error. Where θ
    is 0 the heading error is exact (θ_r − 0); elsewhere θ = 5 rad, which also checks the
    wrap (θ_r = θ + e_θ − 2π). Terms are at most ~20 (b v_r e_y): rounding to 1e-13."""
    law = GAINS[gains]
    c = law.kernel_consts(None)
    e_x, e_y, e_th = err
    for theta in ((0.0, 5.0) if abs(e_th) >= 1e-3 or e_th == 0.0 else (0.0,)):
        x, y = 1.3, -0.7
        xr = x + math.cos(theta) * e_x - math.sin(theta) * e_y
        yr = y + math.sin(theta) * e_x + math.cos(theta) * e_y
        thr = theta + e_th - (2.0 * math.pi if theta else 0.0)
        for v_r, w_r in REFS:
            ref = (xr, yr, thr, v_r, w_r, 0.3, -0.2)
            got = _ramsete_law(c, _state(x, y, theta), ref)
            mine = _errors((x, y, theta), ref)
            assert mine == pytest.approx(err, abs=1e-14)               # the construction
            assert got[:3] == pytest.approx(mine, abs=1e-14)
            if theta == 0.0:
                assert got[2] == e_th                                  # exact, tiny included
            want = _wpilib(*mine, v_r, w_r, law.b, law.zeta)
            assert got[3:5] == pytest.approx(want, rel=1e-13, abs=1e-13)
            # the docstring's Lyapunov function
            want_v = 0.5 * (mine[0] ** 2 + mine[1] ** 2) + 0.5 * mine[2] ** 2 / law.b
            assert got[7] == pytest.approx(want_v, rel=1e-13, abs=1e-16)


def test_registered_and_dispatched():
    """``tracking = "ramsete"`` names it, its section is its name, and the kernels' generated
    dispatch gives the same numbers as the law."""
    assert TRACKING_REGISTRY["ramsete"] is Ramsete and Ramsete.section_key() == "ramsete"
    law = GAINS["other"]
    s, ref = _state(0.1, 0.2, 0.3), (0.5, 0.1, -0.2, 1.2, 0.4, 0.1, -0.3)
    assert tracking_law(kernel_tracking_consts(law, None), s, ref) == _ramsete_law(law.kernel_consts(None), s, ref)


# ------------------------------------------------------------ the derivatives ------------

@pytest.mark.parametrize("backwards", [False, True], ids=["forwards", "backwards"])
def test_reference_is_consistent(backwards, derivatives):
    """The closed-form reference is a unicycle motion (ẋ_r = v_r cos θ_r, ẏ_r = v_r sin θ_r,
    θ̇_r = ω_r) and its v̇_r, ω̇_r are the rates of v_r, ω_r: checked by finite differences
    (h = 1e-3, 4th order: truncation ~ h⁴ = 1e-12 times derivatives of order 1..10)."""
    h = 1e-3
    for t in np.linspace(0.3, 5.9, 9):
        r = derivatives.sine_reference(t, backwards)
        comp = [derivatives.d4(lambda u, j=j: derivatives.sine_reference(u, backwards)[j], t, h) for j in range(5)]
        assert comp[0] == pytest.approx(r[3] * math.cos(r[2]), abs=1e-10)
        assert comp[1] == pytest.approx(r[3] * math.sin(r[2]), abs=1e-10)
        assert comp[2] == pytest.approx(r[4], abs=1e-10)
        assert comp[3] == pytest.approx(r[5], abs=1e-10)
        assert comp[4] == pytest.approx(r[6], abs=1e-10)


@pytest.mark.parametrize("backwards", [False, True], ids=["forwards", "backwards"])
@pytest.mark.parametrize("gains", list(GAINS))
def test_command_derivatives_are_exact(gains, backwards, derivatives):
    """v̇_c, ω̇_c returned at (pose(t), ref(t)) against the 4th-order central difference of
    v_c, ω_c along the exact arc of the robot at its measured (v, ω) and the closed-form
    reference. h = 1e-3: truncation ~ h⁴/30 |f⁽⁵⁾| (f⁽⁵⁾ <~ 1e4 with k ~ 10 1/s) ~ 3e-10,
    rounding ~ 1e-16 |f|/h ~ 1e-12; measured at most 7.6e-11, asserted 1e-8 absolute on
    derivatives of up to ~50 (the smallest of the dk/dt e_x terms here is 1.8e-3, of the
    b v_r sinc'(e_θ) ė_θ e_y terms, where e_θ ≠ 0, 3.4e-3: leaving either out would fail)."""
    c = GAINS[gains].kernel_consts(None)
    for now, d_vc, d_wc, d_eth, eth_rate in derivatives.motions(lambda pose, v, w, ref: _ramsete_law(
            c, (*pose, v, w, 0.0, 0.0, 0.0), ref), backwards):
        assert abs(now[2]) < 2.0                               # far from the wrap at ±π
        assert d_vc == pytest.approx(now[5], abs=1e-8)
        assert d_wc == pytest.approx(now[6], abs=1e-8)
        # and the errors' rates are those of the motion (the law's e_x, e_y, e_θ are the
        # pose's: a check of the stencil itself)
        assert d_eth == pytest.approx(eth_rate, abs=1e-9)


# ------------------------------------------------------------ Lyapunov -------------------

def circle(t, v_r, radius):
    """A circle of ``radius`` driven at constant v_r (backwards if v_r < 0) from the origin,
    heading 0: (x_r, y_r, θ_r, v_r, ω_r, 0, 0), ω_r = v_r / radius."""
    w_r = v_r / radius
    th = w_r * t
    return (v_r / w_r * math.sin(th), -v_r / w_r * (math.cos(th) - 1.0), th, v_r, w_r, 0.0, 0.0)


# initial pose relative to the reference's at t = 0: (dx, dy, dθ) [m, m, rad]
POSES = [(0.5, 0.0, 0.0), (0.0, -0.5, 0.0), (0.0, 0.0, 1.0), (-0.3, 0.4, -1.5), (0.2, 0.3, 2.5)]
CIRCLES = {"forwards": (1.0, 2.0), "backwards": (-0.5, 2.0)}
T_END = 12.0


@pytest.fixture(scope="module")
def closed_loops():
    """With perfect velocity tracking, v = v_c and ω = ω_c: the unicycle integrated by DOP853
    at rtol 1e-12, atol 1e-14, on a dense grid of 2401 points."""
    c = Ramsete().kernel_consts(None)
    runs = {}
    for name, (v_r, radius) in CIRCLES.items():
        for j, (dx, dy, dth) in enumerate(POSES):
            def rhs(t, q):
                out = _ramsete_law(c, _state(*q), circle(t, v_r, radius))
                return [out[3] * math.cos(q[2]), out[3] * math.sin(q[2]), out[4]]

            t = np.linspace(0.0, T_END, 2401)
            sol = solve_ivp(rhs, (0.0, T_END), [dx, dy, dth], method="DOP853", t_eval=t, rtol=1e-12, atol=1e-14)
            assert sol.success
            outs = np.array([_ramsete_law(c, _state(*q), circle(tt, v_r, radius)) for tt, q in zip(t, sol.y.T)])
            runs[(name, j)] = (t, sol.y, outs)
    return runs


@pytest.mark.parametrize("pose", range(len(POSES)))
@pytest.mark.parametrize("name", list(CIRCLES))
def test_lyapunov_decreases_and_the_error_converges(closed_loops, name, pose):
    """V = (e_x² + e_y²)/2 + e_θ²/(2b) decreases at every step of the grid (to the rounding
    of V itself, ε V(0) ~ 4e-17: allowed 1e-15 V(0); measured largest rise 3e-23, at the
    noise floor), the heading error never reaches the wrap, and the error converges. The
    linearised loop (ė_y = v_r e_θ − ω_r e_x, ė_θ = −k e_θ − b v_r e_y) has the poles of
    s² + k s + b v_r², damping ≈ ζ √(1 + ω_r²/(b v_r²)): its slowest decay rate is
    ζ √b |v_r| = 3.8 1/s forwards, 1.9 1/s backwards (v_r = −0.5); after 12 s the error has
    shrunk by e^{-23} at least, V by e^{-46} = 1e-20: asserted V(12 s) < 1e-12 V(0)
    (measured 5e-30 forwards, 1.5e-20 backwards, the linear rate) and a position error
    below 1 µm (measured at most 5e-11 m)."""
    t, q, outs = closed_loops[(name, pose)]
    V = outs[:, 7]
    assert np.all(np.abs(outs[:, 2]) < math.pi - 0.3)
    assert np.all(np.diff(V) <= 1e-15 * V[0]), np.max(np.diff(V))
    # strictly: it falls over every tenth of the run, until it reaches the floor set by the
    # integrator's atol and the rounding of the reference's 2 m coordinates (|e| ~ 1e-14,
    # V ~ 1e-28): asserted where V is above 1e-20
    coarse = V[::240]
    assert np.all(np.diff(coarse)[coarse[:-1] > 1e-20] < 0.0)
    assert V[-1] < 1e-12 * V[0], V[-1] / V[0]
    assert math.hypot(outs[-1, 0], outs[-1, 1]) < 1e-6 and abs(outs[-1, 2]) < 1e-6


@pytest.mark.parametrize("name", list(CIRCLES))
def test_lyapunov_rate_is_the_stated_one(closed_loops, name, derivatives):
    """V̇ at states along each closed loop equals the docstring's −k e_x² − (k/b) e_θ²,
    k = 2ζ √(ω_r² + b v_r²) (the cross terms cancel). V̇ is measured, not derived: the
    compiled law's V at the pose moved along its own commanded velocity, q + τ (v_c cos θ,
    v_c sin θ, ω_c), against the reference at t + τ, differentiated in τ at 0 by a 4th-order
    central difference (τ = 1e-4 s: truncation ~ τ⁴ V⁽⁵⁾ ~ 1e-16 · 1e5 V, rounding ~ 1e-16
    V/τ = 1e-12 V). Measured deviation at most 1.1e-12 of the run's largest |V̇|: asserted 1e-7
    of the local V̇ plus 1e-10 of the largest (a cross term left over, v_r e_y sin e_θ (1 −
    1/1), or a k off by 1 %, would be O(1e-2) of it)."""
    law = Ramsete()
    c = law.kernel_consts(None)
    v_r, radius = CIRCLES[name]
    k = 2.0 * law.zeta * math.sqrt((v_r / radius) ** 2 + law.b * v_r ** 2)
    tau = 1e-4
    for pose in range(len(POSES)):
        t, q, outs = closed_loops[(name, pose)]
        rates, stated = [], []
        for i in range(0, len(t), 20):
            qi, o = q[:, i], outs[i]
            qdot = np.array([o[3] * math.cos(qi[2]), o[3] * math.sin(qi[2]), o[4]])

            def V(d, qi=qi, qdot=qdot, ti=t[i]):
                return _ramsete_law(c, _state(*(qi + d * qdot)), circle(ti + d, v_r, radius))[7]

            rates.append(derivatives.d4(V, 0.0, tau))
            stated.append(-k * o[0] ** 2 - k / law.b * o[2] ** 2)
        rates, stated = np.array(rates), np.array(stated)
        assert np.all(stated <= 0.0)
        scale = np.max(np.abs(stated))
        assert np.all(np.abs(rates - stated) <= 1e-7 * np.abs(stated) + 1e-10 * scale), \
            np.max(np.abs(rates - stated) / scale)


# ------------------------------------------------------------ through ddmr ---------------

TUNED_PID = {"pid": {"kp": 20.0, "ki": 65.0, "kd": 0.05}}
ENCODER_COUNT_M = 2 * math.pi * 0.10 / 600      # one count of a 600-count encoder on R = 0.1 m


@pytest.mark.parametrize("loop", ["smc", "sta", "pid"])
def test_tracks_the_paper_path_at_1khz(loop):
    """The paper's robot (dynamic model, the assumed DC motors) and path, the default Ramsete
    gains and the loop's defaults (PID: the tuned 20, 65, 0.05; the paper's gains are unstable
    sampled, docs/gains.md), 1 kHz sampled, 20 s. After 10 s the position error stays below
    one count of a 600-count wheel encoder, 1.05 mm (less than the robot could measure), and
    below the module docstring's 0.25 mm. Measured: 0.11 mm (smc), 1.6 µm (sta), 0.9 µm (pid)."""
    spec = build(validate_data({"controller": {"tracking": "ramsete", "velocity_loop": loop,
                                               **(TUNED_PID if loop == "pid" else {})},
                                "simulation": {"mode": "sampled", "duration_s": 20.0}}))
    r = spec.simulate()
    m = run_metrics(r, spec.metrics)
    assert r.ok and r.meta["plant"].is_dc
    assert m["max_position_error_late_m"] < ENCODER_COUNT_M
    assert m["max_position_error_late_m"] < 0.25e-3, m["max_position_error_late_m"]
    assert r["x"][-1] == pytest.approx(20.0, abs=0.01)            # it got to the end of the line
