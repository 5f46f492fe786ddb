"""PID velocity loop: the kernel against the control law written out by hand, the sampled
derivative, and back-calculation anti-windup against its closed-form fixed point."""

import math

import numpy as np
import pytest

from ddmr import PIDGains, PIDVelocity, Plant
from ddmr.control.pid import pid_law

U_MAX = 12.0


def consts(velocity, plant=Plant()):
    return velocity.kernel_consts(plant)


def call(cc, e_v, e_w, xc, u_max=U_MAX):
    u_r, u_l, *rates = pid_law(e_v, e_w, np.asarray(xc, float), cc, u_max)
    return u_r, u_l, np.array(rates)


@pytest.mark.parametrize("seed", range(3))
def test_pure_p_law(seed):
    """ki = kd = 0: u_1 = kp_v e_v, u_2 = kp_ω e_ω, u_R = (u_1 + u_2)/2, u_L = (u_1 − u_2)/2
    (raw, unsaturated), and the integrators never move, even when the wheels saturate."""
    rng = np.random.default_rng(seed)
    kp_v, kp_w = rng.uniform(1, 200, 2)
    cc = consts(PIDVelocity(linear=PIDGains(kp=kp_v), angular=PIDGains(kp=kp_w)))
    for _ in range(50):
        e_v, e_w = rng.uniform(-1, 1, 2)
        xc = np.r_[0.0, 0.0, rng.uniform(-1, 1, 2), 0.0, 0.0]     # filter state irrelevant (kd = 0)
        u_r, u_l, dxc = call(cc, e_v, e_w, xc)
        # exact up to one rounding of each product and sum
        assert u_r == pytest.approx(0.5 * (kp_v * e_v + kp_w * e_w), rel=1e-14, abs=1e-14)
        assert u_l == pytest.approx(0.5 * (kp_v * e_v - kp_w * e_w), rel=1e-14, abs=1e-14)
        assert dxc[0] == 0.0 and dxc[1] == 0.0
    # the kernel returns the raw command even beyond the supply (the plant saturates it)
    u_r, u_l, _ = call(cc, 10.0, 0.0, np.zeros(6))
    assert u_r == pytest.approx(0.5 * kp_v * 10.0) and u_r > U_MAX


def test_pid_law_by_hand():
    """u = kp e + I + kd (e − z)/τ_d; İ = ki e (unsaturated); ż = (e − z)/τ_d."""
    lin, ang = PIDGains(kp=3.0, ki=2.0, kd=0.1), PIDGains(kp=5.0, ki=1.0, kd=0.2)
    cc = consts(PIDVelocity(linear=lin, angular=ang, derivative_filter_s=0.01))
    e_v, e_w, xc = 0.2, -0.3, [0.4, -0.1, 0.15, -0.25, 0.0, 0.0]
    u1 = 3.0 * 0.2 + 0.4 + 0.1 * (0.2 - 0.15) / 0.01          # = 1.5
    u2 = 5.0 * -0.3 - 0.1 + 0.2 * (-0.3 + 0.25) / 0.01        # = -2.6
    u_r, u_l, dxc = call(cc, e_v, e_w, xc)
    assert (u_r, u_l) == pytest.approx((0.5 * (u1 + u2), 0.5 * (u1 - u2)), abs=1e-13)
    # unsaturated, so the back-calculation term vanishes
    assert dxc[:4] == pytest.approx([2.0 * 0.2, 1.0 * -0.3, (0.2 - 0.15) / 0.01,
                                     (-0.3 + 0.25) / 0.01], abs=1e-13)


def test_sampled_derivative_is_backward_difference():
    """With τ_d = T, forward Euler on the filter gives z_{k+1} = e_k, so the derivative term
    is exactly kd (e_k − e_{k−1}) / T (the module's claim, checked on a random sequence)."""
    T, kd = 1e-3, 0.7
    cc = consts(PIDVelocity(linear=PIDGains(kp=0.0, kd=kd), angular=PIDGains(kp=0.0),
                            derivative_filter_s=T))
    e = np.random.default_rng(5).uniform(-1, 1, 200)
    xc = np.zeros(4)
    xc[2] = e[0]                                   # controller_init's choice: z_0 = e_0
    u1 = []
    for ek in e:
        u_r, u_l, dxc = call(cc, ek, 0.0, xc)
        u1.append(u_r + u_l)
        xc = xc + T * dxc
    back = np.r_[0.0, kd * np.diff(e) / T]
    # z_{k+1} = z_k + T (e_k − z_k)/T is e_k up to one rounding: relative 1e-12 of kd/T ~ 700
    assert np.array(u1) == pytest.approx(back, rel=1e-9, abs=1e-9)


def _tracking_time(g, explicit):
    """Åström's rule, written out here: T_t = √(T_i T_d) with T_i = kp/ki, T_d = kd/kp;
    T_t = T_i when kd = 0; an explicit value wins."""
    if explicit is not None:
        return explicit
    t_i = g.kp / g.ki
    return math.sqrt(t_i * g.kd / g.kp) if g.kd > 0 else t_i


ANTI_WINDUP_CASES = [(PIDGains(kp=95.0, ki=65.0, kd=2.55), None),     # paper gains: T_t = 0.198 s
                     (PIDGains(kp=95.0, ki=65.0), None),               # kd = 0: T_t = 1.46 s
                     (PIDGains(kp=20.0, ki=40.0, kd=0.1), 0.05)]       # explicit T_t


@pytest.mark.parametrize("channel", ["v", "omega"])
@pytest.mark.parametrize("gains, t_t", ANTI_WINDUP_CASES)
def test_anti_windup_bounds_integrator(gains, t_t, channel):
    """A constant error e = 2 that saturates both wheels, integrated as the sampled engine does
    (forward Euler, T = 1 ms).

    Without anti-windup İ = ki e: I_k = ki e k T, without bound.
    With back-calculation İ = ki e + (u_sat − u)/T_t, u = kp e + I (D = 0, the filter sits at
    z = e), u_sat = ±2 U_max = 24 (sum, or difference, of the two saturated wheels):
    the linear recursion I_{k+1} = (1 − T/T_t) I_k + T (ki e + (24 − kp e)/T_t) has the
    closed form I_k = I* (1 − (1 − T/T_t)^k), I* = 24 − kp e + ki e T_t.
    """
    T, e, n = 1e-3, 2.0, 4000
    kw = dict(linear=gains, angular=gains, tracking_time_s=t_t)
    on = consts(PIDVelocity(anti_windup=True, **kw))
    off = consts(PIDVelocity(anti_windup=False, **kw))
    j = 0 if channel == "v" else 1
    e_v, e_w = (e, 0.0) if channel == "v" else (0.0, e)

    def run(cc):
        xc = np.zeros(4)
        xc[2 + j] = e                     # derivative filter at rest on the constant error
        hist = [xc[j]]
        for _ in range(n):
            u_r, u_l, dxc = call(cc, e_v, e_w, xc)
            assert abs(u_r) > U_MAX and abs(u_l) > U_MAX          # saturated throughout
            xc = xc + T * dxc
            hist.append(xc[j])
        return np.array(hist)

    k = np.arange(n + 1)
    i_off = run(off)
    # forward Euler of a constant: I_k = ki e k T, growing linearly without bound
    assert i_off == pytest.approx(gains.ki * e * T * k, rel=1e-10, abs=1e-12)
    assert i_off[-1] == pytest.approx(gains.ki * e * n * T) and np.all(np.diff(i_off) > 0)

    tt = _tracking_time(gains, t_t)
    i_star = 2 * U_MAX - gains.kp * e + gains.ki * e * tt
    i_on = run(on)
    expected = i_star * (1 - (1 - T / tt) ** k)
    # a geometric recursion of 4000 steps: rounding accumulates to ~1e-12 of |I*| (~50)
    assert i_on == pytest.approx(expected, rel=1e-9, abs=1e-9)
    # bounded by its fixed point, and far below the windup without anti-windup
    assert np.max(np.abs(i_on)) <= abs(i_star) * (1 + 1e-12)
    assert np.max(np.abs(i_on)) < 0.5 * i_off[-1]


def test_anti_windup_inactive_when_unsaturated():
    g = PIDGains(kp=2.0, ki=3.0, kd=0.01)
    on = consts(PIDVelocity(linear=g, angular=g, anti_windup=True))
    off = consts(PIDVelocity(linear=g, angular=g, anti_windup=False))
    xc = [0.3, -0.2, 0.1, 0.05, 0.0, 0.0]
    a = call(on, 0.5, 0.4, xc)
    b = call(off, 0.5, 0.4, xc)
    assert a[0] == b[0] and a[1] == b[1]
    assert np.array_equal(a[2][:4], b[2][:4])


# --------------------------------------------------------------- validation ---------------

@pytest.mark.parametrize("field", ["kp", "ki", "kd"])
@pytest.mark.parametrize("bad, exc", [(-1.0, ValueError), (math.nan, ValueError),
                                      (math.inf, ValueError), (True, TypeError), ("1", TypeError)])
def test_pid_gains_validation(field, bad, exc):
    kw = {"kp": 1.0, field: bad}
    with pytest.raises(exc, match=f"`{field}`"):
        PIDGains(**kw)


def test_pid_velocity_validation():
    with pytest.raises(TypeError, match="`linear`"):
        PIDVelocity(linear=(1.0, 0.0, 0.0))
    with pytest.raises(TypeError, match="`angular`"):
        PIDVelocity(angular=None)
    for bad in (0.0, -1e-3, math.nan):
        with pytest.raises(ValueError, match="`derivative_filter_s`"):
            PIDVelocity(derivative_filter_s=bad)
        with pytest.raises(ValueError, match="`tracking_time_s`"):
            PIDVelocity(tracking_time_s=bad)
    assert PIDVelocity().linear == PIDGains(kp=95.0, ki=65.0, kd=2.55)     # Table A2
