"""Nonlinear model-predictive control (NMPC) of the unicycle, solved with CasADi + IPOPT.

At its own rate (``rate_hz``, 20 Hz by default: every ``T`` seconds, a whole number of
control periods) the planner solves, from the measured pose ``x₀ = (x, y, θ)`` and the
command it is applying now ``u₀ = (v, ω)``::

    min  Σ_{i=1..N} w_i [ q_p ‖p_i − p_r,i‖² + 2 q_θ (1 − cos(θ_i − θ_r,i))
                          + r_v (v_i − v_r,i)² + r_ω (ω_i − ω_r,i)² ]      (w_N = terminal_weight, else 1)
    s.t. x_{i+1} = RK4 of ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω over T, u linear from u_i to u_{i+1}
         |v_i| <= v_max,  |ω_i| <= ω_max                                   (velocities)
         |v_{i+1} − v_i| <= a_v,max T,  |ω_{i+1} − ω_i| <= a_ω,max T        (accelerations)
         |v_i ± L ω_i| <= R ω_wheel,max                                    (wheel speeds)

over a horizon of ``N`` intervals, the reference sampled at the nodes. The commands are
interpolated linearly between the nodes (a first-order hold: continuous, with a bounded
slope), so between two solves the velocity loop below runs at the control period on the
ramp from ``u₀`` to the first planned node ``u₁``, and gets its slope as the commands'
derivative (its feed-forward): the multi-rate cascade of a real robot. Each solve is
warm-started from the last one, shifted by one interval.

The solve is taken as instantaneous in simulated time (its wall time is reported: the
mean, p95 and worst per solve, and the IPOPT iterations). A solve that fails (IPOPT does
not report success) keeps the last plan, shifted: the failures are counted and warned of.
It runs in Python between the compiled segments of the single-run engine only (``ddmr
run``, ``ddmr compare`` without a sweep); a sweep refuses it.

The compiled part (:func:`_nmpc_law`) reads the plan where the engine writes it, in four
extra columns of the reference (:data:`PLAN_COLUMNS`): the commands and their slopes.

References
----------
J. B. Rawlings, D. Q. Mayne, M. M. Diehl, "Model Predictive Control: Theory, Computation,
and Design", 2nd ed., Nob Hill, 2017 (the formulation); J. A. E. Andersson et al.,
"CasADi: a software framework for nonlinear optimization and optimal control", Math. Prog.
Comp. 11, 2019; A. Wächter, L. T. Biegler, "On the implementation of an interior-point
filter line-search algorithm for large-scale nonlinear programming", Math. Prog. 106, 2006
(IPOPT); PythonRobotics' ``model_predictive_speed_and_steer_control`` (the same idea on a
linearised model).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import NamedTuple

import numpy as np

from .._jit import jit_inline
from .backstepping import tracking_errors
from .protocol import TrackingLaw, param, register_tracking

#: The reference's extra columns that carry the plan to the compiled law: ``v_c, ω_c`` and
#: their time derivatives ``v̇_c, ω̇_c`` at each row.
PLAN_COLUMNS = ("v_plan", "omega_plan", "v_dot_plan", "omega_dot_plan")
_PLAN = 7                       # the first plan column (after REF_LABELS' seven)
N_REF_COLUMNS = _PLAN + len(PLAN_COLUMNS)
_MARGIN = 1e-6                  # relative: the NLP's limits inside the real ones


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class NonlinearMPC(TrackingLaw):
    """NMPC weights, horizon, rate and constraints (see the module docstring)."""

    rate_hz: float = param(20.0, unit="Hz", symbol="1/T", gt=0.0,
                           description="solve rate: 1/rate_hz must be a whole number of control periods")
    horizon_steps: int = param(20, symbol="N", ge=2, le=200,
                               description="intervals of the horizon (N T seconds ahead)")
    q_position: float = param(200.0, unit="1/m^2", symbol="q_p", gt=0.0, log=True,
                              description="weight of the squared position error")
    q_heading: float = param(5.0, unit="1/rad^2", symbol="q_θ", ge=0.0,
                             description="weight of the heading error (2 (1 − cos e_θ))")
    r_v: float = param(1.0, unit="s^2/m^2", symbol="r_v", ge=0.0,
                       description="weight of the squared deviation from the reference speed")
    r_omega: float = param(0.1, unit="s^2/rad^2", symbol="r_ω", ge=0.0,
                           description="weight of the squared deviation from the reference yaw rate")
    terminal_weight: float = param(10.0, symbol="w_N", ge=1.0,
                                   description="factor on the last node's cost")
    v_max_m_s: float = param(2.0, unit="m/s", symbol="v_max", gt=0.0, description="speed limit")
    omega_max_rad_s: float = param(4.0, unit="rad/s", symbol="ω_max", gt=0.0, description="yaw-rate limit")
    a_v_max_m_s2: float = param(10.0, unit="m/s^2", symbol="a_v,max", gt=0.0,
                                description="acceleration limit")
    a_omega_max_rad_s2: float = param(30.0, unit="rad/s^2", symbol="a_ω,max", gt=0.0,
                                      description="yaw-acceleration limit")
    wheel_max_rad_s: float = param(0.0, unit="rad/s", symbol="ω_wheel,max", ge=0.0,
                                   description="wheel-speed limit; 0: 90 % of the motors' no-load speed "
                                               "U_max/(K_b N) (none with ideal torque)")
    max_iterations: int = param(100, symbol="", ge=1, le=10_000, description="IPOPT iterations per solve")
    name = "nmpc"
    title = "NMPC"
    summary = "nonlinear MPC of the unicycle with velocity, acceleration and wheel-speed limits (CasADi + IPOPT)"
    builtin = True
    single_run_only = True

    class Consts(NamedTuple):
        """What the compiled law reads of it (the plan comes in the reference's columns)."""

        rate_hz: float

    def __post_init__(self) -> None:
        super(NonlinearMPC, self).__post_init__()
        for name in ("horizon_steps", "max_iterations"):
            value = getattr(self, name)
            if isinstance(value, float) and not value.is_integer():
                raise ValueError(f"`{name}` must be a whole number, got {value!r}.")

    def wheel_limit_rad_s(self, nominal) -> float:
        """The wheel-speed limit [rad/s] for the nominal plant ``nominal`` (inf: none)."""
        if self.wheel_max_rad_s > 0.0:
            return float(self.wheel_max_rad_s)
        if nominal.is_dc:
            m = nominal.motor
            return 0.9 * m.supply_voltage_v / (m.back_emf_constant_v_s_rad * m.gear_ratio)
        return math.inf

    def timing_problem(self, period_s: float) -> str | None:
        m = 1.0 / (self.rate_hz * period_s)
        n = int(round(m))
        if n >= 1 and abs(m - n) <= 1e-6 * n:
            return None
        rate = 1.0 / period_s       # suggest the nearest whole-Hz rate that divides the control rate
        whole = [r for r in range(1, int(rate) + 1) if abs(rate / r - round(rate / r)) < 1e-9] \
            if abs(rate - round(rate)) < 1e-9 and rate < 1e6 else []
        near = min(whole, key=lambda r: abs(r - self.rate_hz)) if whole else 1.0 / (max(1, n) * period_s)
        return (f"rate_hz: {self.rate_hz:g} Hz: 1/rate_hz must be a whole number of control periods "
                f"({period_s:g} s), got {m:.6g}; e.g. rate_hz = {near:g}")

    def samples_per_solve(self, period_s: float) -> int:
        """Control periods between two solves; ``ValueError`` unless ``1/rate_hz`` is a whole
        number of them."""
        problem = self.timing_problem(period_s)
        if problem is not None:
            raise ValueError(f"controller.{self.section_key()}.{problem}")
        return int(round(1.0 / (self.rate_hz * period_s)))

    def solves(self, period_s: float, n_steps: int) -> int:
        """The solves of a run of ``n_steps`` control periods (one at sample 0, then one
        every :meth:`samples_per_solve`), as :class:`Planner` makes them."""
        return n_steps // self.samples_per_solve(period_s) + 1

    def solve_steps(self, period_s: float, n_steps: int) -> int:
        """The planning work of a run: its :meth:`solves` times ``horizon_steps`` (an IPOPT
        iteration costs about as much per interval of the horizon), which
        :func:`ddmr.analysis.run.check_run_fits` bounds."""
        return self.solves(period_s, n_steps) * int(self.horizon_steps)

    def planner(self, nominal, trajectory, period_s: float, n_steps: int) -> Planner:
        """The planner of one run (the engine calls it): see :class:`Planner`."""
        return Planner(self, nominal, trajectory, period_s, n_steps)


class Planner:
    """The NMPC of one run: :meth:`fill` solves at sample ``k`` and writes the plan into the
    reference rows the compiled law reads until the next solve; :meth:`stats` reports."""

    columns = PLAN_COLUMNS      # the reference's extra columns it writes

    def __init__(self, law: NonlinearMPC, nominal, trajectory, period_s: float, n_steps: int):
        try:
            import casadi as ca
        except ImportError as err:      # pragma: no cover - a dependency of ddmr
            raise RuntimeError("tracking = \"nmpc\" needs CasADi: pip install casadi") from err
        self.every = law.samples_per_solve(period_s)
        self.T = self.every * period_s
        self.N = N = int(law.horizon_steps)
        self.law = law
        n_solves = n_steps // self.every + 1
        self._ref = trajectory.sample(np.arange(n_solves + N + 1) * self.T)     # the reference at the nodes
        self.v_max, self.w_max = law.v_max_m_s, law.omega_max_rad_s
        self.dv, self.dw = law.a_v_max_m_s2 * self.T, law.a_omega_max_rad_s2 * self.T
        self.wheel = law.wheel_limit_rad_s(nominal)
        R, L = nominal.robot.wheel_radius_m, nominal.robot.half_track_m
        self.R, self.L = R, L
        self._solver, self._lbg, self._ubg, self._lbx, self._ubx = self._build(ca, law, R, L)
        self._w = None          # the last solution (primal), its multipliers
        self._lam_g = self._lam_x = None
        self.u = None           # the command at the current node
        self.times, self.iterations, self.failures = [], [], 0

    def _build(self, ca, law, R, L):
        N, T = self.N, self.T
        X = ca.SX.sym("X", 3, N)            # nodes 1..N
        U = ca.SX.sym("U", 2, N)
        P = ca.SX.sym("P", 5 + 5 * N)       # x0 (3), u0 (2), then per node: x_r, y_r, θ_r, v_r, ω_r
        x_prev, u_prev = P[0:3], P[3:5]

        def f(x, u):
            return ca.vertcat(u[0] * ca.cos(x[2]), u[0] * ca.sin(x[2]), u[1])

        cost, g = 0, []
        for i in range(N):
            ua, ub = u_prev, U[:, i]
            um = 0.5 * (ua + ub)
            k1 = f(x_prev, ua)
            k2 = f(x_prev + 0.5 * T * k1, um)
            k3 = f(x_prev + 0.5 * T * k2, um)
            k4 = f(x_prev + T * k3, ub)
            g.append(X[:, i] - (x_prev + T / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)))
            g.append(ub - ua)                                           # accelerations
            g.append(ca.vertcat(ub[0] + L * ub[1], ub[0] - L * ub[1]))  # wheel speeds × R
            r = P[5 + 5 * i: 10 + 5 * i]
            w = law.terminal_weight if i == N - 1 else 1.0
            cost += w * (law.q_position * ((X[0, i] - r[0]) ** 2 + (X[1, i] - r[1]) ** 2)
                         + 2.0 * law.q_heading * (1.0 - ca.cos(X[2, i] - r[2]))
                         + law.r_v * (ub[0] - r[3]) ** 2 + law.r_omega * (ub[1] - r[4]) ** 2)
            x_prev, u_prev = X[:, i], ub
        w_dec = ca.vertcat(ca.reshape(X, -1, 1), ca.reshape(U, -1, 1))
        nlp = {"x": w_dec, "f": cost, "g": ca.vertcat(*g), "p": P}
        opts = {"expand": True, "print_time": False, "error_on_fail": False,
                "ipopt": {"print_level": 0, "sb": "yes", "max_iter": int(law.max_iterations), "tol": 1e-8,
                          "warm_start_init_point": "yes", "warm_start_bound_push": 1e-9,
                          "warm_start_mult_bound_push": 1e-9, "mu_init": 1e-5}}
        solver = ca.nlpsol("nmpc", "ipopt", nlp, opts)
        # the limits a hair inside (IPOPT meets its constraints to ~1e-8): what it returns keeps
        # the real ones, which _feasible then checks exactly
        s = 1.0 - _MARGIN
        wr = s * self.R * self.wheel
        one = np.array([0.0, 0.0, 0.0, -s * self.dv, -s * self.dw, -wr, -wr])
        lbg = np.tile(one, N)
        lbx = np.concatenate([np.full(3 * N, -np.inf), np.tile([-s * self.v_max, -s * self.w_max], N)])
        return solver, lbg, -lbg, lbx, -lbx

    def _params(self, j: int, pose, u0) -> np.ndarray:
        nodes = self._ref[j + 1: j + 1 + self.N, :5]
        return np.concatenate([pose, u0, nodes.ravel()])

    def _guess(self, j: int, u0):
        N = self.N
        if self._w is None:     # cold: the reference itself, its speeds within the limits
            nodes = self._ref[j + 1: j + 1 + N]
            u = np.column_stack([np.clip(nodes[:, 3], -self.v_max, self.v_max),
                                 np.clip(nodes[:, 4], -self.w_max, self.w_max)])
            return np.concatenate([nodes[:, :3].ravel(), u.ravel()])
        X = self._w[:3 * N].reshape(N, 3)
        U = self._w[3 * N:].reshape(N, 2)
        return np.concatenate([np.vstack([X[1:], X[-1:]]).ravel(), np.vstack([U[1:], U[-1:]]).ravel()])

    def fill(self, k: int, pose, velocity, ref: np.ndarray, ref_step: int, period_s: float) -> None:
        """Solve at sample ``k`` (a multiple of :attr:`every`) from the measured ``pose`` (3,)
        and write the plan into the rows ``k ref_step .. (k + every) ref_step`` of ``ref``'s
        :data:`PLAN_COLUMNS`. ``velocity``: the measured ``(v, ω)``, the first node's command
        before any plan."""
        j = k // self.every
        if self.u is None:
            self.u = np.array([np.clip(velocity[0], -self.v_max, self.v_max),
                               np.clip(velocity[1], -self.w_max, self.w_max)])
        u0 = self.u
        p = self._params(j, np.asarray(pose, dtype=float), u0)
        args = dict(x0=self._guess(j, u0), p=p, lbx=self._lbx, ubx=self._ubx, lbg=self._lbg, ubg=self._ubg)
        if self._lam_g is not None:
            args.update(lam_g0=self._lam_g, lam_x0=self._lam_x)
        wall = time.perf_counter()
        sol = self._solver(**args)
        self.times.append(time.perf_counter() - wall)
        st = self._solver.stats()
        self.iterations.append(int(st.get("iter_count", 0)))
        w = np.asarray(sol["x"]).ravel()
        u1 = w[3 * self.N: 3 * self.N + 2]
        if st.get("success") and np.all(np.isfinite(w)) and self._feasible(u0, u1):
            self._w = w
            self._lam_g = np.asarray(sol["lam_g"]).ravel()
            self._lam_x = np.asarray(sol["lam_x"]).ravel()
        else:
            self.failures += 1
            if self._w is not None:             # the last plan, shifted
                self._w = self._guess(j, u0)
                u1 = self._w[3 * self.N: 3 * self.N + 2]
            else:
                u1 = u0.copy()
        lo, hi = k * ref_step, min((k + self.every) * ref_step, ref.shape[0] - 1)
        tau = (np.arange(lo, hi + 1) - lo) * (period_s / ref_step)
        slope = (u1 - u0) / self.T
        ref[lo:hi + 1, _PLAN] = u0[0] + slope[0] * tau
        ref[lo:hi + 1, _PLAN + 1] = u0[1] + slope[1] * tau
        ref[lo:hi + 1, _PLAN + 2] = slope[0]
        ref[lo:hi + 1, _PLAN + 3] = slope[1]
        self.u = u1.copy()

    def _feasible(self, u0, u1) -> bool:
        """Whether the first step of a solution keeps every limit, exactly."""
        v, w = u1
        wr = self.R * self.wheel
        return bool(abs(v) <= self.v_max and abs(w) <= self.w_max
                    and abs(v - u0[0]) <= self.dv and abs(w - u0[1]) <= self.dw
                    and abs(v + self.L * w) <= wr and abs(v - self.L * w) <= wr)

    def stats(self) -> dict:
        """The solves of the run: count, wall time per solve [s] (mean, p95, max), IPOPT
        iterations (mean, max) and the failures."""
        t = np.array(self.times) if self.times else np.zeros(1)
        it = np.array(self.iterations) if self.iterations else np.zeros(1)
        return dict(rate_hz=1.0 / self.T, solves=len(self.times), solve_time_mean_s=float(t.mean()),
                    solve_time_p95_s=float(np.percentile(t, 95)), solve_time_max_s=float(t.max()),
                    iterations_mean=float(it.mean()), iterations_max=int(it.max()), failures=self.failures,
                    wheel_max_rad_s=self.wheel)


@jit_inline
def _nmpc_law(c, s, ref):
    ex, ey, eth = tracking_errors(s[0], s[1], s[2], ref)
    return ex, ey, eth, ref[_PLAN], ref[_PLAN + 1], ref[_PLAN + 2], ref[_PLAN + 3], math.nan


NonlinearMPC.law = _nmpc_law
register_tracking(NonlinearMPC)
