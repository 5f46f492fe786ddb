"""Computed-torque velocity loop (``velocity_loop = "computed_torque"``).

* With a perfect model the velocity errors decay as exp(−λ t), exactly: checked on the logged
  signals of a continuous-mode run, the residual shown to be RK4's (it falls 16 times when
  the step halves).
* With a heavier chassis the module docstring's theory, ė_v = −β λ e_v + (1 − β) v̇_c with
  β = M_v/M_v' (ω = 0): the law on the plant instant by instant, a ramp command integrated
  here (pole −β λ, residual (1 − β) a/(β λ)), and a whole straight-line run whose v channel
  the theory reduces to a linear ODE in closed form (continuous mode) or a linear map
  (sampled mode); the degradation grows with the mismatch as predicted.
* It tracks the paper's path with DC motors at 1 kHz sampled.
"""

import math

import numpy as np
import pytest

import ddmr
from ddmr import IdealTorque, Plant, RobotParams
from ddmr.analysis.metrics import run_metrics
from ddmr.control.computed_torque import ComputedTorqueVelocity
from ddmr.model import plant_derivative

K1 = 1.5                      # the kinematic law's k1 (the scenario's default, Table A2)
M_C, M_V = 0.65, 0.85         # chassis mass and M_v of Table A1 [kg]
M_W = 0.027885                # M_ω [kg m²] (SPEC §1.4, with I = 0.0203225 and 2 L² I_w/R²)


def _scenario(**sections):
    data = {"actuator": {"kind": "torque", "torque_limit_nm": 1e4}}     # never reached (max 3.6 N m)
    for key, value in sections.items():
        data.setdefault(key, {}).update(value)
    return ddmr.scenario.build(ddmr.scenario.validate_data(data)).simulate()


def _beta_v(factor):
    """M_v/M_v' for a chassis ``factor`` times the model's: M_v = m_c + 2 m_w + 2 I_w/R²."""
    return M_V / (M_V + (factor - 1.0) * M_C)


# ------------------------------------------------------------ perfect model --------------

def _perfect_model_run(rates, substeps):
    return _scenario(
        controller={"velocity_loop": "computed_torque",
                    "computed_torque": {"rate_v": rates[0], "rate_w": rates[1]}},
        simulation={"mode": "continuous", "duration_s": 3.0, "substeps": substeps,
                    "initial_pose": [0.0, 0.1, 0.3], "initial_velocity": [0.2, -0.5]})


@pytest.mark.parametrize("rates", [(50.0, 50.0), (20.0, 35.0)], ids=["default", "distinct"])
def test_perfect_model_errors_decay_exponentially(rates):
    """Nominal = real, ideal torque drives that never limit, controller in continuous time:
    e_v = v_c − v and e_ω = ω_c − ω (the logged signals) are e(0) exp(−λ t) over the sine
    (3 s, before the transition at 2π, where the reference jumps). The pose error at the
    start makes them 1.0 m/s and 3.5 rad/s. Measured worst deviations, relative to e(0):
    7.4e-11 and 8.4e-11 (default rates) at the scenario's 0.25 ms RK4 step, and 16 times
    less at half the step, as RK4's global error should: asserted below 1e-9 and at least 8
    times less at half the step. (A rate off by 0.1 % would leave 4e-4.)"""
    runs = {n: _perfect_model_run(rates, n) for n in (4, 8)}
    deviation = {}
    for n, r in runs.items():
        assert r.ok
        t = r.t_s
        deviation[n] = []
        for lam, (cmd, meas) in zip(rates, (("v_c", "v"), ("omega_c", "omega"))):
            e = r[cmd] - r[meas]
            assert abs(e[0]) > 0.5                       # not a vacuous check: 1.0 and 3.5
            deviation[n].append(np.max(np.abs(e - e[0] * np.exp(-lam * t))) / abs(e[0]))
    for coarse, fine in zip(deviation[4], deviation[8]):
        assert coarse < 1e-9, deviation
        assert fine < coarse / 8, deviation


# ------------------------------------------------------------ mismatch: the law ---------

NOMINAL = Plant(actuator=IdealTorque(torque_limit_nm=1e4))


def _heavier(factor):
    return Plant(robot=RobotParams(chassis_mass_kg=M_C * factor), actuator=IdealTorque(torque_limit_nm=1e4))


LOOP = ComputedTorqueVelocity(rate_v=50.0, rate_w=30.0)


def _law(s, e_v, e_w, vc_dot, wc_dot, loop=LOOP):
    k = loop.kernel_consts(NOMINAL)
    return ComputedTorqueVelocity.law(k, np.asarray(s, float), e_v, e_w, vc_dot, wc_dot, np.zeros(2),
                                      NOMINAL.consts(), 1e4)


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("factor", [1.0, 1.3])
def test_law_on_a_heavier_chassis(factor, seed):
    """ė = ẋ_c − ẋ on the real (heavier) plant under the nominal model's law, at random
    states. v channel at ω = 0 (no m_c d ω² term): ė_v = −β λ_v e_v + (1 − β) v̇_c, the
    docstring's formula, β = M_v/M_v'. ω channel at v = 0 likewise, with β_ω = M_ω/M_ω'
    (the chassis' mass is in I through m_c d²). Elsewhere the drifts differ too (f = m_c' d
    ω²/M_v' against the model's f̂ = m_c d ω²/M_v): ė_v = −β λ e_v + (1 − β) v̇_c + β f̂ − f,
    which the docstring's (1 − β)(v̇_c − f̂) equals only where f = f̂."""
    rng = np.random.default_rng(seed)
    real = _heavier(factor)
    beta_v = _beta_v(factor)
    m_w = M_W + (factor - 1.0) * M_C * 0.12 ** 2
    beta_w = M_W / m_w
    e_v, e_w = rng.uniform(-0.5, 0.5, 2)
    vc_dot, wc_dot = rng.uniform(-3, 3, 2)
    for s, check in (([0.0, 0.0, 0.3, rng.uniform(-1.5, 1.5), 0.0], "v"),
                     ([0.0, 0.0, 0.3, 0.0, rng.uniform(-4, 4)], "w"),
                     ([0.0, 0.0, 0.3, rng.uniform(-1.5, 1.5), rng.uniform(-4, 4)], "both")):
        tau = _law(s + [0.0, 0.0, 0.0], e_v, e_w, vc_dot, wc_dot)[:2]
        sd = plant_derivative(s, tau, real)
        v, w = s[3], s[4]
        if check in ("v", "both"):
            f_hat, f = M_C * 0.12 * w * w / M_V, factor * M_C * 0.12 * w * w / (M_V / beta_v)
            want = -beta_v * LOOP.rate_v * e_v + (1 - beta_v) * vc_dot + beta_v * f_hat - f
            # terms up to λ e ~ 25 m/s² cancel: 1e-12 absolute
            assert vc_dot - sd[3] == pytest.approx(want, abs=1e-12)
        if check in ("w", "both"):
            f_hat, f = -M_C * 0.12 * w * v / M_W, -factor * M_C * 0.12 * w * v / m_w
            want = -beta_w * LOOP.rate_w * e_w + (1 - beta_w) * wc_dot + beta_w * f_hat - f
            assert wc_dot - sd[4] == pytest.approx(want, abs=1e-12)


def _ramp_response(factor, a, e0, rate, t_end=0.6, h=1e-4):
    """The v channel alone (ω = 0, which stays 0), the command a ramp v_c = a t + v_c0: the
    nominal model's law on the heavier plant, integrated here by RK4; returns (t, e_v)."""
    real = _heavier(factor)
    loop = ComputedTorqueVelocity(rate_v=rate, rate_w=30.0)
    v_c0 = 0.4

    def vdot(t, v):
        e = v_c0 + a * t - v
        tau = _law([0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0, 0.0], e, 0.0, a, 0.0, loop)[:2]
        return plant_derivative([0.0, 0.0, 0.0, v, 0.0], tau, real)[3]

    n = int(round(t_end / h))
    t = np.arange(n + 1) * h
    v = np.empty(n + 1)
    v[0] = v_c0 - e0
    for i in range(n):
        ti, vi = t[i], v[i]
        k1 = vdot(ti, vi)
        k2 = vdot(ti + h / 2, vi + h / 2 * k1)
        k3 = vdot(ti + h / 2, vi + h / 2 * k2)
        k4 = vdot(ti + h, vi + h * k3)
        v[i + 1] = vi + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return t, v_c0 + a * t - v


def test_ramp_command_pole_and_residual_error():
    """A commanded acceleration a = 1 m/s² from e(0) = 0.1 m/s: e(t) = e_∞ + (e(0) − e_∞)
    exp(−β λ t) with e_∞ = (1 − β) a/(β λ) (the docstring). For the 30 % heavier chassis
    β = 0.8134, e_∞ = 4.59 mm/s, the pole −40.7 1/s instead of −50. RK4 at 0.1 ms on this
    linear ODE: global error at most ~ t (βλ)⁵ h⁴/120 e(0) = 1.6e-11 m/s (β = 1, 0.6 s);
    measured 2e-13; asserted 5e-11. And the degradation grows as predicted: e_∞ = (M_v'/M_v
    − 1) a/λ, linear in the added mass (measured to 1.2e-8 relative)."""
    a, e0, lam = 1.0, 0.1, 50.0
    residuals = []
    for factor in (1.0, 1.1, 1.3, 1.6):
        beta = _beta_v(factor)
        t, e = _ramp_response(factor, a, e0, lam)
        e_inf = (1 - beta) * a / (beta * lam)
        assert e == pytest.approx(e_inf + (e0 - e_inf) * np.exp(-beta * lam * t), rel=0, abs=5e-11)
        # the pole, read off the transient alone (not from the closed form)
        early = (t > 0.01) & (t < 0.1)
        slope = np.polyfit(t[early], np.log(np.abs(e[early] - e[-1])), 1)[0] if factor != 1.0 else None
        if slope is not None:
            # e[-1] is e_∞ to exp(−20) of e(0): no bias on the slope
            assert slope == pytest.approx(-beta * lam, rel=1e-3)
        residuals.append(e[-1])
    assert residuals[0] == pytest.approx(0.0, abs=1e-9)                   # perfect model: none
    added = np.array([0.1, 0.3, 0.6]) * M_C / M_V
    assert residuals[1:] == pytest.approx(added * a / lam, rel=1e-6)
    assert np.all(np.diff(residuals) > 0)
    assert residuals[2] == pytest.approx(4.588e-3, rel=1e-3)             # the 1.3: 4.59 mm/s


# ------------------------------------------------------------ mismatch: a whole run -----

def _line_run(factor, mode, substeps=4):
    return _scenario(
        trajectory={"kind": "line"},
        controller={"velocity_loop": "computed_torque"},
        disturbances={"mismatch": {"chassis_mass_kg": factor}},
        simulation={"mode": mode, "duration_s": 4.0, "substeps": substeps})


FACTORS = (1.0, 1.1, 1.3, 1.6)


def _line_matrix(beta, lam=50.0):
    """On the line y = 0 from rest at the origin, ω_c = ω = 0 throughout, e_x = t − x, v_c = 1
    + k₁ e_x, v̇_c = k₁ (1 − v). With w = 1 − v the docstring's ė_v = −β λ e_v + (1 − β) v̇_c
    is (ė_x, ẇ) = A (e_x, w), A = [[0, 1], [−β λ k₁, −β (k₁ + λ)]]; e_v = k₁ e_x + w."""
    return np.array([[0.0, 1.0], [-beta * lam * K1, -beta * (K1 + lam)]])


def _flow(A, t, x0):
    """exp(A t) x0 for each t (rows), by the eigenvectors of A (its poles are real and
    distinct: the discriminant β²(k₁ + λ)² − 4 β λ k₁ > 0 for β <= 1)."""
    mu, vec = np.linalg.eig(A)
    assert np.all(np.isreal(mu)) and abs(mu[0] - mu[1]) > 1.0
    c = np.linalg.solve(vec, np.asarray(x0, float))
    return (np.exp(np.outer(np.asarray(t), mu.real)) * c.real) @ vec.real.T


@pytest.fixture(scope="module")
def line_runs():
    return {(f, mode, n): _line_run(f, mode, n) for f in FACTORS for mode in ("continuous", "sampled")
            for n in ((4, 8) if mode == "continuous" and f == 1.3 else (4,))}


@pytest.mark.parametrize("factor", FACTORS)
def test_line_run_follows_the_theory_continuous(line_runs, factor):
    """The logged (e_x, e_v) of the whole 4 s run against exp(A t) (e_x, w)(0). Measured
    worst deviation of e_v 3.2e-11 m/s (factor 1.3; 7.6e-11 with the perfect model) at the
    0.25 ms step, 2.0e-12 at half the step (RK4's 16): asserted 1e-9 m/s."""
    r = line_runs[(factor, "continuous", 4)]
    assert r.ok and np.max(np.abs(r["omega"])) == 0.0 and np.max(np.abs(r["y"])) == 0.0
    A = _line_matrix(_beta_v(factor))
    x0 = np.array([r["e_x"][0], 1.0 - r["v"][0]])
    sol = _flow(A, r.t_s, x0)
    e_v = r["v_c"] - r["v"]
    assert e_v[0] == pytest.approx(1.0)                       # from rest: e_v(0) = v_r = 1 m/s
    assert np.max(np.abs(r["e_x"] - sol[:, 0])) < 1e-10
    assert np.max(np.abs(e_v - (K1 * sol[:, 0] + sol[:, 1]))) < 1e-9
    if factor == 1.3:
        fine = line_runs[(factor, "continuous", 8)]
        dev = [np.max(np.abs(run["v_c"] - run["v"] - (K1 * sol[:, 0] + sol[:, 1]))) for run in (r, fine)]
        assert dev[1] < dev[0] / 8, dev


@pytest.mark.parametrize("factor", FACTORS)
def test_line_run_follows_the_theory_sampled(line_runs, factor):
    """The same run with the 1 kHz zero-order-hold controller. Over a period the torque is
    held and ω = 0, so v̇ = β b_v u_k is constant: with w = 1 − v and a = β (v̇_c + λ e_v)
    at the sample, w' = w − T a and e_x' = e_x + T w − T² a/2, exactly (RK4 integrates a
    quadratic exactly). The logged run matches the map to rounding (measured 1e-15 m/s):
    asserted 1e-12."""
    r = line_runs[(factor, "sampled", 4)]
    beta, lam, T = _beta_v(factor), 50.0, 1e-3
    e_x, w = r["e_x"][0], 1.0 - r["v"][0]
    ex_pred, ev_pred = [e_x], [K1 * e_x + w]
    for _ in range(len(r.t_s) - 1):
        acc = beta * (K1 * w + lam * (K1 * e_x + w))
        e_x, w = e_x + T * w - 0.5 * T * T * acc, w - T * acc
        ex_pred.append(e_x)
        ev_pred.append(K1 * e_x + w)
    assert np.max(np.abs(r["e_x"] - ex_pred)) < 1e-12
    assert np.max(np.abs(r["v_c"] - r["v"] - np.array(ev_pred))) < 1e-12


def test_line_run_degrades_with_the_mismatch(line_runs):
    """The departure of e_v from the perfect model's grows with the mismatch as the theory
    predicts (measured 0.028, 0.078, 0.143 m/s for 1.1, 1.3, 1.6, the predictions' to 1e-10)."""
    perfect = line_runs[(1.0, "continuous", 4)]
    e_perfect = perfect["v_c"] - perfect["v"]
    departures, predicted = [], []
    for factor in FACTORS[1:]:
        r = line_runs[(factor, "continuous", 4)]
        departures.append(np.max(np.abs(r["v_c"] - r["v"] - e_perfect)))
        sol = _flow(_line_matrix(_beta_v(factor)), r.t_s, [0.0, 1.0])
        sol1 = _flow(_line_matrix(1.0), r.t_s, [0.0, 1.0])
        predicted.append(np.max(np.abs((K1 * sol[:, 0] + sol[:, 1]) - (K1 * sol1[:, 0] + sol1[:, 1]))))
    assert departures == pytest.approx(predicted, abs=1e-9)
    assert np.all(np.diff(departures) > 0) and departures[0] > 0.01


# ------------------------------------------------------------ the paper's experiment ----

def test_tracks_the_paper_path_with_dc_motors_at_1khz():
    """The paper's robot and path with the (assumed) DC motors, 1 kHz sampled: after 10 s the
    position error stays below 1 mm, one count of a 600-count wheel encoder (measured
    0.073 mm; 4e-5 mm after 15 s)."""
    r = ddmr.scenario.build(ddmr.scenario.validate_data({
        "controller": {"velocity_loop": "computed_torque"},
        "simulation": {"mode": "sampled", "control_period_s": 1e-3}})).simulate()
    m = run_metrics(r)
    assert r.ok and r.meta["plant"].is_dc
    assert m["max_position_error_late_m"] < 2 * math.pi * 0.10 / 600, m["max_position_error_late_m"]
    assert np.max(r["position_error"][r.t_s >= 15.0]) < 1e-5
    assert m["supply_saturated_fraction"] < 0.05                  # measured 0.008: it is the law, not the limit
    assert r["x"][-1] == pytest.approx(20.0, abs=0.01)
