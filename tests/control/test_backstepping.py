"""Kinematic backstepping (Kanayama): Lyapunov decrease with perfect velocity tracking,
exact command derivatives, angle wrapping, and the error definitions.

The closed loop here is the kinematic model alone, ẋ = v_c cos θ, ẏ = v_c sin θ, θ̇ = ω_c,
integrated with scipy (DOP853, rtol 1e-11), with only the law itself taken from ddmr. The
Lyapunov function and the errors are recomputed in the test from the reference and the pose.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import ddmr
from ddmr.control.backstepping import Backstepping, backstepping, wrap_angle

GAINS = {"moderate": (1.0, 10.0, 3.0), "paper": (1.5, 100.0, 25.0)}
TRAJS = {"line": ddmr.Line(), "line-slow-diag": ddmr.Line(heading_rad=0.7, speed_m_s=0.5),
         "circle": ddmr.Circle(radius_m=2.0), "circle-cw": ddmr.Circle(radius_m=1.5, clockwise=True)}
OFFSETS = [(0.5, 0.5, 1.0), (-0.5, 0.5, -1.0), (0.5, -0.5, -1.0), (-0.5, -0.5, 1.0)]


def errors(ref, q):
    """SPEC §3.1 errors, recomputed here (ref: (..., 7), q: (..., 3))."""
    dx, dy, th = ref[..., 0] - q[..., 0], ref[..., 1] - q[..., 1], q[..., 2]
    ex = np.cos(th) * dx + np.sin(th) * dy
    ey = -np.sin(th) * dx + np.cos(th) * dy
    eth = np.angle(np.exp(1j * (ref[..., 2] - th)))          # wrapped, independently of ddmr
    return ex, ey, eth


def closed_loop(traj, q0, k, t_end=10.0, n=1001):
    k1, k2, k3 = k

    def rhs(t, q):
        out = backstepping(q[0], q[1], q[2], 0.0, 0.0, traj.sample(t), k1, k2, k3)
        v_c, w_c = out[3], out[4]
        return [v_c * math.cos(q[2]), v_c * math.sin(q[2]), w_c]

    t = np.linspace(0.0, t_end, n)
    sol = solve_ivp(rhs, (0.0, t_end), q0, method="DOP853", rtol=1e-11, atol=1e-12, t_eval=t,
                    dense_output=True)
    assert sol.success
    return t, sol


@pytest.mark.parametrize("offset", OFFSETS)
@pytest.mark.parametrize("gains", list(GAINS))
@pytest.mark.parametrize("traj_name", list(TRAJS))
def test_lyapunov_decreases_and_errors_vanish(traj_name, gains, offset):
    traj, k = TRAJS[traj_name], GAINS[gains]
    k1, k2, k3 = k
    q0 = traj.sample(0.0)[:3] + np.array(offset)
    t, sol = closed_loop(traj, q0, k)
    ref = traj.sample(t)
    ex, ey, eth = errors(ref, sol.y.T)
    V = 0.5 * (ex ** 2 + ey ** 2) + (1.0 - np.cos(eth)) / k2
    # monotone: V̇ = −k1 e_x² − (k3/k2) v_r sin² e_θ <= 0. The allowance (1e-12, against
    # V(0) ≈ 0.25-0.3) is for solver noise; measured: every ΔV between samples is < −1e-18,
    # strictly decreasing in all 32 cases.
    assert np.all(np.diff(V) <= 1e-12)
    # the errors go to zero: measured V(10 s)/V(0) <= 4.7e-7 over all cases. The slowest is
    # the 0.5 m/s line with moderate gains: linearised, e_θ'' + k3 v_r e_θ' + k2 v_r² e_θ = 0
    # has roots −0.75 ± 1.39i, so V ~ e^(−1.5 t) ≈ 3e-7 at 10 s, as measured. 1e-4 is a
    # conservative bound that still demands four decades of decay.
    assert V[-1] / V[0] < 1e-4
    # measured worst final error 1.3e-3 (m or rad); 1e-2 bound
    assert max(abs(ex[-1]), abs(ey[-1]), abs(eth[-1])) < 1e-2
    # V computed here agrees with the kernel's own V (last output), along the trajectory
    lyap = np.array([backstepping(*q, 0.0, 0.0, r, k1, k2, k3)[7] for q, r in zip(sol.y.T[::50], ref[::50])])
    assert lyap == pytest.approx(V[::50], rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("gains", list(GAINS))
@pytest.mark.parametrize("traj_name", ["line", "circle"])
def test_lyapunov_rate_closed_form(traj_name, gains):
    """dV/dt along the solution equals −k1 e_x² − (k3/k2) v_r sin² e_θ (Kanayama 1990)."""
    traj, (k1, k2, k3) = TRAJS[traj_name], GAINS[gains]
    q0 = traj.sample(0.0)[:3] + np.array([0.3, -0.4, 0.8])
    t, sol = closed_loop(traj, q0, (k1, k2, k3), t_end=3.0, n=31)
    h = 1e-4

    def V(tt):
        ex, ey, eth = errors(traj.sample(tt), sol.sol(tt).T)
        return 0.5 * (ex ** 2 + ey ** 2) + (1.0 - np.cos(eth)) / k2

    tt = t[1:-1]
    dV_fd = (V(tt + h) - V(tt - h)) / (2 * h)
    ex, ey, eth = errors(traj.sample(tt), sol.sol(tt).T)
    dV = -k1 * ex ** 2 - (k3 / k2) * traj.sample(tt)[:, 3] * np.sin(eth) ** 2
    # central difference, h = 0.1 ms: measured max error 1.3e-8 against |V̇| up to 0.41;
    # asserted at 1e-7 (7x margin, 4e6 times smaller than the rate itself).
    assert dV_fd == pytest.approx(dV, rel=0, abs=1e-7)


def test_command_derivatives_along_a_trajectory():
    """v̇_c, ω̇_c from backstepping() equal the time derivatives of v_c(t), ω_c(t) along a
    closed-loop trajectory where the robot does move at (v, ω) = (v_c, ω_c)."""
    traj = ddmr.FigureEight(size_m=2.0, period_s=12.0)      # v̇_r, ω̇_r ≠ 0
    k = (1.0, 10.0, 3.0)
    t, sol = closed_loop(traj, np.array([0.3, -0.2, 0.3]), k, t_end=4.0, n=41)

    def commands(tt):
        q = sol.sol(tt)
        out = backstepping(q[0], q[1], q[2], 0.0, 0.0, traj.sample(tt), *k)
        v_c, w_c = out[3], out[4]
        out = backstepping(q[0], q[1], q[2], v_c, w_c, traj.sample(tt), *k)   # measured = commanded
        return np.array(out[3:7])

    # 5-point central difference, h = 0.5 ms: truncation O(h^4) is negligible; what is left
    # is the solver's dense-output error (~1e-11) amplified by the gains. Measured max error
    # 7.6e-9 on v̇_c (|v̇_c| up to 1.2 m/s²) and 7.0e-8 on ω̇_c (|ω̇_c| up to 25 rad/s²),
    # independent of h in 0.1..1 ms (so it is not truncation). Asserted at 1e-6: >= 14x margin.
    h = 5e-4
    for tt in t[1:-1]:
        f = [commands(tt + j * h)[:2] for j in (-2, -1, 1, 2)]
        fd = (f[0] - 8 * f[1] + 8 * f[2] - f[3]) / (12 * h)
        _, _, vcd, wcd = commands(tt)
        assert fd[0] == pytest.approx(vcd, rel=0, abs=1e-6)
        assert fd[1] == pytest.approx(wcd, rel=0, abs=1e-6)


@pytest.mark.parametrize("seed", range(5))
def test_command_derivatives_for_any_measured_velocity(seed):
    """The derivatives use the measured (v, ω) through the pose kinematics: check them as
    the directional derivative along (v cos θ, v sin θ, ω) plus the reference's time
    derivative, at random poses and velocities (central differences in time)."""
    rng = np.random.default_rng(seed)
    traj = ddmr.FigureEight(size_m=1.5, period_s=9.0)
    k1, k2, k3 = rng.uniform(0.5, 3.0), rng.uniform(5.0, 100.0), rng.uniform(1.0, 25.0)
    t0 = rng.uniform(0.0, 9.0)
    q = traj.sample(t0)[:3] + rng.uniform(-0.5, 0.5, 3)
    v, w = rng.uniform(-1.0, 2.0), rng.uniform(-3.0, 3.0)
    qdot = np.array([v * math.cos(q[2]), v * math.sin(q[2]), w])

    def vc_wc(dt):
        qq = q + dt * qdot                     # first order in dt: exact for the derivative
        out = backstepping(*qq, v, w, traj.sample(t0 + dt), k1, k2, k3)
        return np.array(out[3:5])

    h = 1e-5
    fd = (vc_wc(h) - vc_wc(-h)) / (2 * h)
    out = backstepping(*q, v, w, traj.sample(t0), k1, k2, k3)
    # The pose path q + dt q̇ differs from the true flow at O(dt²), which does not affect the
    # first derivative; central-difference truncation O(h²) ~1e-10, rounding ~1e-16·100/h ~2e-9.
    # Measured worst relative error 1e-9 (|ω̇_c| up to 100 rad/s²); asserted at 1e-8 rel.
    assert fd == pytest.approx([out[5], out[6]], rel=1e-8, abs=1e-8)


def test_error_definitions_and_commands_by_hand():
    """A hand-made case: robot at (1, 2) heading π/2, reference at (1.5, 2.25) heading π/2
    + 0.3, v_r = 0.8, ω_r = 0.1 ⇒ e_x = 0.25 (ahead, along y), e_y = −0.5 (to the right)."""
    ref = np.array([1.5, 2.25, math.pi / 2 + 0.3, 0.8, 0.1, 0.0, 0.0])
    k1, k2, k3 = 1.5, 100.0, 25.0
    ex, ey, eth, vc, wc, vcd, wcd, V = backstepping(1.0, 2.0, math.pi / 2, 0.8, 0.1, ref, k1, k2, k3)
    assert (ex, ey, eth) == pytest.approx((0.25, -0.5, 0.3), abs=1e-14)
    assert vc == pytest.approx(0.8 * math.cos(0.3) + 1.5 * 0.25, abs=1e-14)
    assert wc == pytest.approx(0.1 + 100 * 0.8 * (-0.5) + 25 * 0.8 * math.sin(0.3), abs=1e-12)
    assert V == pytest.approx(0.5 * (0.25 ** 2 + 0.5 ** 2) + (1 - math.cos(0.3)) / 100, abs=1e-15)


def test_error_wraps_across_pi():
    """θ_r = π − 0.1 and θ = −π + 0.1 differ by −0.2 rad, not by 2π − 0.2."""
    ref = np.array([0.0, 0.0, math.pi - 0.1, 1.0, 0.0, 0.0, 0.0])
    eth = backstepping(0.0, 0.0, -math.pi + 0.1, 0.0, 0.0, ref, 1.0, 10.0, 3.0)[2]
    assert eth == pytest.approx(-0.2, abs=1e-12)


# --------------------------------------------------------------------- wrap_angle ---------

def test_wrap_angle_at_plus_minus_pi():
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(-math.pi) == math.pi            # (−π, π]: −π maps to +π
    assert wrap_angle(3 * math.pi) == pytest.approx(math.pi, abs=1e-15)
    assert wrap_angle(-3 * math.pi) == pytest.approx(math.pi, abs=1e-15)
    assert wrap_angle(0.0) == 0.0
    assert wrap_angle(2 * math.pi) == pytest.approx(0.0, abs=1e-15)


def test_wrap_angle_range_and_congruence():
    rng = np.random.default_rng(3)
    a = np.concatenate([rng.uniform(-50, 50, 2000), rng.uniform(-4, 4, 2000),
                        [k * math.pi / 2 for k in range(-12, 13)]])
    w = np.array([wrap_angle(x) for x in a])
    assert np.all(w > -math.pi) and np.all(w <= math.pi)
    n = (a - w) / (2 * math.pi)
    # a − w is an integer multiple of 2π, to rounding of |a| <= 50 (~1e-14 rad)
    assert np.max(np.abs(n - np.round(n))) < 1e-13
    inside = np.abs(a) < math.pi
    assert np.array_equal(w[inside], a[inside])        # already in range: unchanged


def test_wrap_angle_just_above_minus_pi_is_unchanged():
    a = float(np.nextafter(-math.pi, 0.0))
    assert wrap_angle(a) == a


def test_backstepping_gain_validation():
    for name in ("k1", "k2", "k3"):
        for bad in (0.0, -1.0, math.nan, math.inf):
            with pytest.raises(ValueError, match=f"`{name}`"):
                Backstepping(**{name: bad})
        with pytest.raises(TypeError, match=f"`{name}`"):
            Backstepping(**{name: "1"})
    assert (Backstepping().k1, Backstepping().k2, Backstepping().k3) == (1.5, 100.0, 25.0)
