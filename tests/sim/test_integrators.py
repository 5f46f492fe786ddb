"""Fixed-step integration against high-accuracy scipy solves, and observed orders.

Reference: scipy DOP853 at rtol = 1e-13, atol = 1e-14 (tighter than 1e-11: at rtol = 1e-11
the reference's own error, 1.3e-10 A in the currents, is what RK4 reaches at h = 0.16 ms and
would flatten the convergence plot), cross-checked against Radau at rtol = 1e-11. Inputs
are piecewise constant and the reference is integrated stretch by stretch between input
changes (tests/conftest.py), so neither solver ever steps across a jump.
"""

import math

import numba
import numpy as np
import pytest

import ddmr
from ddmr.model import Payload, Plant
from ddmr.sim import INTEGRATORS
from ddmr.sim.integrators import rk_combine, rk_update, tuple_step

# 2 s, eight 0.25 s levels exciting both channels (common and differential), one beyond the
# 12 V supply (15 V: saturated), one at zero.
LEVELS = np.array([[12, 12], [12, -6], [-4, 9], [15, 3], [0, 0], [-12, -8], [6, 11], [2, -2]],
                  dtype=float)


def profile(row_dt):
    n = int(round(2.0 / row_dt))
    t = np.arange(n + 1) * row_dt
    u = LEVELS[np.minimum(np.floor(t / 0.25 + 1e-9).astype(int), 7)]
    return t, u


@pytest.fixture(scope="module")
def dense(piecewise_ivp):
    """Rows every 0.25 ms (= the default max_step_s) so that the electrical transients right
    after each voltage step (τ_e = 0.9 ms) are sampled."""
    t, u = profile(2.5e-4)
    return t, u, piecewise_ivp(Plant(), t, u)


@pytest.fixture(scope="module")
def coarse(piecewise_ivp):
    """Rows every 5 ms: a common multiple of the step sizes of the convergence study."""
    t, u = profile(5e-3)
    return t, u, piecewise_ivp(Plant(), t, u)


def test_reference_solvers_agree(dense, piecewise_ivp):
    t, u, ref = dense
    radau = piecewise_ivp(Plant(), t, u, method="Radau", rtol=1e-11, atol=1e-12)
    # measured: 5e-13 on the pose, 1.6e-10 on v, ω, 2.1e-8 A on the currents (Radau's dense
    # output between its steps); both far below the errors measured in the tests below.
    assert np.max(np.abs(radau[:, :3] - ref[:, :3])) < 1e-11
    assert np.max(np.abs(radau[:, 3:5] - ref[:, 3:5])) < 2e-9
    assert np.max(np.abs(radau[:, 5:] - ref[:, 5:])) < 2e-7
    # the profile really excites both channels and the saturation
    assert np.ptp(ref[:, 3]) > 1.0 and np.ptp(ref[:, 4]) > 5.0 and np.ptp(ref[:, 1]) > 0.5


def test_default_step_error(dense):
    """ddmr.replay at the default max_step_s = 0.25 ms against the reference.

    Measured max errors: pose 8.8e-9 (m, rad), v 1.4e-6 m/s, ω 9.4e-6 rad/s, currents
    1.8e-4 A, all peaking in the electrical transient just after a voltage step (the current
    error decays with τ_e; 50 ms after a step it is below 1e-9 A). Asserted with a ~5x margin.
    """
    t, u, ref = dense
    err = np.abs(ddmr.replay(Plant(), t, u) - ref)
    assert np.max(err[:, :3]) < 5e-8
    assert np.max(err[:, 3]) < 7e-6
    assert np.max(err[:, 4]) < 5e-5
    assert np.max(err[:, 5:]) < 1e-3
    # relative to the largest current of the run (~10 A) the current error is ~2e-5
    assert np.max(err[:, 5:]) / np.max(np.abs(ref[:, 5:])) < 1e-4


# Step sizes (divisors of the 5 ms row spacing) in each scheme's asymptotic range, chosen by
# measurement: coarser RK4 steps are pre-asymptotic (the electrical pole gives h λ ≈ -0.7 at
# 0.625 ms, pairwise order 4.4) and RK4 at 2.5 ms is unstable; finer ones would approach the
# reference's 1e-12 floor. Measured errors (max over states and rows):
#   rk4   h = 0.3125, 0.156, 0.078 ms: 3.1e-5, 1.7e-6, 9.8e-8      -> fitted order 4.15
#   heun  h = 0.156, 0.078, 0.039, 0.0195 ms: 1.2e-3 .. 1.6e-5      -> fitted order 2.06
#   euler h = 0.125, 0.0625, 0.03125, 0.0156 ms: 1.3e-2 .. 1.7e-3   -> fitted order 0.96
#   midpoint (as heun)                                              -> fitted order 2.06
ORDER_CASES = [("rk4", (16, 32, 64), 4), ("heun", (32, 64, 128, 256), 2),
               ("midpoint", (32, 64, 128, 256), 2), ("euler", (40, 80, 160, 320), 1)]


@pytest.mark.parametrize("name, divisors, order", ORDER_CASES, ids=[c[0] for c in ORDER_CASES])
def test_observed_order_of_convergence(coarse, name, divisors, order):
    t, u, ref = coarse
    hs = np.array([5e-3 / n for n in divisors])
    errs = np.array([np.max(np.abs(ddmr.replay(Plant(), t, u, max_step_s=h, integrator=name) - ref))
                     for h in hs])
    slope = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    # ±0.3 around the nominal order: a scheme of the next order down or up would be off by 1
    assert abs(slope - order) <= 0.3, (name, errs, slope)
    assert INTEGRATORS[name].order == order
    assert np.all(np.diff(errs) < 0)


@pytest.mark.parametrize("name", sorted(INTEGRATORS))
def test_tableau_order_conditions(name):
    """Butcher order conditions (independent of the kernels): consistency c_i = Σ_j a_ij,
    and Σ b = 1; b·c = 1/2; b·c² = 1/3, b·A c = 1/6; and the four of order 4."""
    tab = INTEGRATORS[name]
    a, b, c = tab.a, tab.b, tab.c
    assert np.allclose(a.sum(axis=1), c, atol=1e-15)
    assert np.allclose(np.triu(a), 0.0)                       # explicit
    conditions = {1: [(b.sum(), 1.0)],
                  2: [(b @ c, 1 / 2)],
                  3: [(b @ c ** 2, 1 / 3), (b @ a @ c, 1 / 6)],
                  4: [(b @ c ** 3, 1 / 4), (b @ (c * (a @ c)), 1 / 8), (b @ a @ c ** 2, 1 / 12),
                      (b @ a @ a @ c, 1 / 24)]}
    for p in range(1, tab.order + 1):
        for lhs, rhs in conditions[p]:
            assert lhs == pytest.approx(rhs, abs=1e-15)
    # and it is not of a higher order than it claims (at least one condition fails)
    if tab.order < 4:
        assert any(abs(lhs - rhs) > 1e-3 for lhs, rhs in conditions[tab.order + 1])
    # the engine samples the reference on a half-step grid
    assert set(np.round(2 * c, 12)) <= {0.0, 1.0, 2.0}


@numba.njit(inline="always")
def _pendulum(s, g, c):
    """A damped pendulum with a drive: nonlinear, and every entry feeds the others."""
    return (s[1], -g * math.sin(s[0]) - c * s[1] + 0.3 * s[2], -0.5 * s[2] + s[0] * s[1])


@numba.njit
def _array_step(s, g, c, h, a, b):
    """The tableau step on arrays, as the single-run loop takes it."""
    stages, tmp = np.empty((b.shape[0], 3)), np.empty(3)
    for i in range(b.shape[0]):
        rk_combine(s, h, a[i], stages, i, 3, tmp)
        d = _pendulum(tmp, g, c)
        for m in range(3):
            stages[i, m] = d[m]
    rk_update(s, h, b, stages, 3)


@pytest.mark.parametrize("name", sorted(INTEGRATORS))
def test_the_tuple_step_is_the_tableau_step_bit_for_bit(name):
    """:func:`tuple_step` writes out each tableau's step: the same bits as the array form,
    over many states and steps, and a different result for every other tableau."""
    tab = INTEGRATORS[name]
    step = tuple_step("step", tab, _pendulum, 3, "g, c")
    rng = np.random.default_rng(5)
    for s0 in rng.normal(scale=2.0, size=(50, 3)):
        h = float(rng.uniform(1e-3, 0.2))
        arr = s0.copy()
        _array_step(arr, 9.81, 0.4, h, tab.a, tab.b)
        assert step((s0[0], s0[1], s0[2]), 9.81, 0.4, h) == tuple(arr)
        for other in set(INTEGRATORS) - {name}:
            o = s0.copy()
            _array_step(o, 9.81, 0.4, h, INTEGRATORS[other].a, INTEGRATORS[other].b)
            assert not np.array_equal(o, arr)


def test_unknown_integrator_is_rejected():
    with pytest.raises(ValueError, match="integrator"):
        ddmr.replay(Plant(), [0.0, 1.0], [[1.0, 1.0], [1.0, 1.0]], integrator="rk45")


def test_payload_event_inside_an_interval(piecewise_ivp):
    """A payload landing between two rows splits the step there (row spacing 10 ms, payload
    at 0.3337 s): the result matches a reference that switches the plant at that instant."""
    t, u = profile(1e-2)
    t, u = t[t <= 0.8], u[t <= 0.8]
    pay = Payload(mass_kg=1.0, time_s=0.3337)
    plant = Plant()
    got = ddmr.replay(plant, t, u, payload=pay)
    ref = piecewise_ivp(plant, t, u, plant_after=plant.with_payload(1.0), t_switch=0.3337)
    no_pay = ddmr.replay(plant, t, u)
    # the payload matters (measured: 0.41 m/s difference in v by the end) ...
    assert np.max(np.abs(no_pay[:, 3] - ref[:, 3])) > 0.1
    # ... and is applied at the right instant: measured 4.5e-9 (m, rad, m/s, rad/s) and
    # 1.1e-7 A at these 10 ms rows (the electrical transients have decayed by then); ~5x margin.
    assert np.max(np.abs(got[:, :5] - ref[:, :5])) < 3e-8
    assert np.max(np.abs(got[:, 5:] - ref[:, 5:])) < 1e-6
    # landing it 10 ms late is visible (measured 0.36 rad/s): the timing is really tested
    late = ddmr.replay(plant, t, u, payload=Payload(mass_kg=1.0, time_s=0.3437))
    assert np.max(np.abs(late[:, 3:5] - ref[:, 3:5])) > 0.05


def test_replay_argument_checks():
    with pytest.raises(ValueError, match="t_s"):
        ddmr.replay(Plant(), [0.0, 1.0, 1.0], np.zeros((3, 2)))
    with pytest.raises(ValueError, match="inputs"):
        ddmr.replay(Plant(), [0.0, 1.0], np.zeros((3, 2)))
    with pytest.raises(ValueError, match="max_step_s"):
        ddmr.replay(Plant(), [0.0, 1.0], np.zeros((2, 2)), max_step_s=0.0)
    with pytest.raises(ValueError, match="finite"):
        ddmr.replay(Plant(), [0.0, 1.0], [[math.nan, 0.0], [0.0, 0.0]])


# -------------------------------------------------------- closed loop, continuous mode ----

def _continuous_runs(controller, integrator, substeps, duration_s=1.0):
    labels = ("x", "y", "theta", "v", "omega", "i_R", "i_L")
    return {n: ddmr.simulate(Plant(), controller, ddmr.SineThenLine(), duration_s=duration_s,
                             mode="continuous", substeps=n, integrator=integrator).state(labels)
            for n in substeps}


_PID = ddmr.TrackingController(velocity=ddmr.PIDVelocity(
    linear=ddmr.PIDGains(kp=95.0, ki=65.0, kd=0.25), angular=ddmr.PIDGains(kp=95.0, ki=65.0, kd=0.25)))
_SMC_BL = ddmr.TrackingController(velocity=ddmr.SlidingModeVelocity(boundary_layer_v=0.2,
                                                                    boundary_layer_w=0.2))

# Self-convergence of the continuous-time closed loop (controller at every RK stage), 1 s of
# SineThenLine from rest (the first second holds the largest errors: the catch-up under
# saturation), logged at 1 ms, substeps n = 4..128 (h = 0.25 ms .. 7.8 µs). The controller
# saturates its wheel commands (and the SMC uses sat(σ/φ)): the right-hand side is Lipschitz
# but has kinks, where any RK scheme loses its order above 2 (one step straddling a kink
# commits an O(h^2) local error). Expected observed order: min(p, 2). Measured fitted orders
# of max|z_n − z_2n| over all states:
#   PID   rk4 1.67 (pairwise 0.9 .. 2.6: kinks landing at random within steps), heun 2.00,
#         euler 1.08;   SMC (φ = 0.2) rk4 1.62, heun 1.86.
# (SMC with sgn(σ), φ = 0, chatters once sliding and converges only at order ≈ 0.5 in the
# currents: discontinuous right-hand side; not asserted.)
CONT_CASES = [("pid", _PID, "rk4", 1.3, None), ("pid", _PID, "heun", 1.5, None),
              ("pid", _PID, "euler", 0.7, 1.3), ("smc", _SMC_BL, "rk4", 1.2, None),
              ("smc", _SMC_BL, "heun", 1.3, None)]


@pytest.mark.parametrize("name, controller, integrator, lo, hi", CONT_CASES,
                         ids=[f"{c[0]}-{c[2]}" for c in CONT_CASES])
def test_continuous_mode_self_convergence(name, controller, integrator, lo, hi):
    ns = (4, 8, 16, 32, 64, 128)
    runs = _continuous_runs(controller, integrator, ns)
    diffs = np.array([np.max(np.abs(runs[a] - runs[b])) for a, b in zip(ns[:-1], ns[1:])])
    h = 1e-3 / np.array(ns[:-1])
    slope = np.polyfit(np.log(h), np.log(diffs), 1)[0]
    assert slope >= lo, (diffs, slope)
    if hi is not None:
        assert slope <= hi, (diffs, slope)
    # and over 4 halvings the differences shrank at least 10x (first order alone gives 16x)
    assert diffs[-1] < diffs[0] / 10
