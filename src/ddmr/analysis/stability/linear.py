"""The linearised loop: the one-sample map of the single-run engine, its equilibrium, its poles
and their channels (see :mod:`ddmr.analysis.stability`)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ...model.plant import I_L, I_R, N_MEASURED, N_STATE, OMEGA, TAU_PEAK, THETA, V, X, Y
from ...control.tracking import N_CTRL_STATE
from ...sim.bundles import Carry, Clock, Phases, Sensing
from ...sim.disturbances import N_NOISE

_SYMMETRIC = (X, V)              # the v channel's physical states (and i_R + i_L)
_ANTISYMMETRIC = (Y, THETA, OMEGA)


class AnalysisError(ValueError):
    """What ``ddmr analyze`` cannot analyse, one line."""


#: |ρ − 1| below this is "marginal" (a pose left uncorrected, e.g. pure pursuit with k_x = 0)
MARGINAL = 1e-9


@dataclasses.dataclass
class Pieces:
    """The loop as plant + controller + delay: ``x = (plant, controller, q_1..q_d)``."""

    A: np.ndarray            # closed loop
    B: np.ndarray            # input: the applied (u_Σ, u_Δ) added at the plant's input
    C: np.ndarray            # output: the controller's (u_Σ, u_Δ) as applied (after the delay)
    keep: list[int]          # the states kept (the active ones)
    assembled_error: float   # max |A − engine's map| over the active states, relative


@dataclasses.dataclass
class LoopModel:
    """The pieces of one linearisation (states: the non-inert ones of the engine's map)."""

    period_s: float
    speed_m_s: float
    labels: list[str]
    closed: np.ndarray               # the engine's one-sample map, linearised (n, n)
    poles: np.ndarray                # its eigenvalues
    channels: list[str]              # "v", "omega", "controller" or "coupled", per pole
    equilibrium: np.ndarray          # the full engine state at the equilibrium
    saturated: bool                  # the equilibrium's inputs at their limit


def _steady_row(v: float) -> np.ndarray:
    return np.array([0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0])


class EngineMap:
    """The single-run engine's one-sample map of one run, on the canonical state
    ``(z, q_1..q_d)``: the kernel state (plant, controller) and the commands of the last
    ``d`` samples (the delay queue, newest first)."""

    def __init__(self, spec, plant, period_s: float, speed: float, substeps: int):
        from ...sim.engine import LOG_LABELS, FINE_LABELS, run_inputs
        from ...sim.integrators import get_integrator
        from ...sim.kernels import kernels
        ctrl, dist = spec.controller, spec.disturbances
        self.plant, self.period, self.speed, self.substeps = plant, float(period_s), float(speed), int(substeps)
        ref0 = _steady_row(speed)
        run = run_inputs(plant, spec.nominal_plant, ctrl, dataclasses.replace(dist, payloads=()), (),
                         [0.0, 0.0, 0.0, speed, 0.0] + [0.0] * (plant.n_state - 5), ref0, self.period)
        if run.timing.any():
            raise AnalysisError("disturbances.control_delay_s, measurement_delay_s, actuator.transport_delay_s: the "
                                "linearisation takes whole periods of actuation delay only, here "
                                f"{run.delay + run.timing[0]:.4g} periods of actuation and "
                                f"{run.timing[1] + run.timing[2]:.4g} of measurement delay; simulate them with "
                                "`ddmr run`, or make the delays whole periods of actuation")
        self.delay = run.delay
        self.k = self.delay + 1              # the sample the map runs (past the queue's start-up)
        self.ref = np.tile(ref0, (self.k + 2, 1))
        self.run = run
        self.kern = kernels(run.cc)
        self.tab = get_integrator(spec.sim_kwargs["integrator"])
        self.noise = np.zeros((self.k + 2, N_NOISE))
        self.log = np.empty((self.k + 2, len(LOG_LABELS)))
        self.fine = np.zeros((1, len(FINE_LABELS)))        # (no plant-rate log)
        self.n = N_STATE + N_CTRL_STATE + 2 * self.delay
        self.z0 = np.concatenate([run.z0, np.zeros(2 * self.delay)])
        # the running peaks held far above any |τ|, |i|: max(peak, |τ|) is then the peak itself, a state
        # that only carries itself along (as the energies), not a kink the differences would see
        self.z0[TAU_PEAK:TAU_PEAK + 4] = 1e300

    def step(self, state: np.ndarray) -> np.ndarray:
        """One sample from ``state``; ``x`` relative to the reference point (which moves ``v T``)."""
        d, k = self.delay, self.k
        z = np.ascontiguousarray(state[:N_STATE + N_CTRL_STATE], dtype=float).copy()
        queue = np.zeros((d + 2, 2))           # (the engine's ring, ddmr.sim.sample.delayed_commands)
        for j in range(1, d + 1):
            queue[(k - j) % (d + 2)] = state[N_STATE + N_CTRL_STATE + 2 * (j - 1):][:2]
        counts = np.zeros(2)
        r = self.run
        timing = np.zeros(3)
        mbuf = np.zeros((2, N_MEASURED))
        self.kern["run_segment"](                  # the engine's own sample k
            Carry(z, counts, queue, mbuf), self.ref, Clock(k + 1, self.substeps, self.period, False, 1), self.tab,
            Phases(r.phases, r.phase_steps, r.jumps), r.pn, r.cc, Sensing(self.noise, 0, d, timing), self.fine,
            self.log, k, k + 1)
        out = np.concatenate([z, np.zeros(2 * d)])
        out[X] -= self.speed * self.period
        for j in range(1, d + 1):
            out[N_STATE + N_CTRL_STATE + 2 * (j - 1):][:2] = queue[(k + 1 - j) % (d + 2)]
        return out

    def command(self) -> np.ndarray:
        """The wheel inputs applied at the last :meth:`step`."""
        from ...sim.engine import COLUMN
        return self.log[self.k, [COLUMN["u_R"], COLUMN["u_L"]]]


def jacobian(f, x: np.ndarray, idx=None, rel: float = 1e-6) -> np.ndarray:
    """Central differences of ``f`` at ``x``: in the coordinates ``idx`` of both input and
    output, (len(idx), len(idx)); with ``idx=None``, of every output in every input."""
    rows = slice(None) if idx is None else idx
    cols = []
    for j in range(x.size) if idx is None else idx:
        h = rel * max(1.0, abs(x[j]))
        xp, xm = x.copy(), x.copy()
        xp[j] += h
        xm[j] -= h
        cols.append((f(xp)[rows] - f(xm)[rows]) / (2.0 * h))
    return np.array(cols).T


def _active(eng: EngineMap, x: np.ndarray) -> list[int]:
    """The states that act on the loop: those whose perturbation moves another state (the
    odometer, the energies and a loop's unused slots only carry themselves along)."""
    J = jacobian(eng.step, x)
    eye = np.eye(eng.n)
    return [j for j in range(eng.n) if not np.allclose(J[:, j], eye[:, j], rtol=0.0, atol=1e-10)]


def pole_labels(spec, d: int) -> list[str]:
    from ...model.plant import KERNEL_STATE
    loop = type(spec.controller.velocity)
    slots = list(getattr(loop, "state", ())) + [""] * N_CTRL_STATE
    ctrl = [f"{loop.name}.{slots[j]}" if slots[j] else f"controller[{j}]" for j in range(N_CTRL_STATE - 2)]
    return ([v.label for v in KERNEL_STATE] + ctrl + ["v_c previous", "omega_c previous"]
            + [f"u_{side} {j} samples ago" for j in range(1, d + 1) for side in ("R", "L")])


def _classify(vec: np.ndarray, idx: list[int]) -> str:
    """The channel of a pole's eigenvector ``vec`` over the engine states ``idx``."""
    pos = {j: i for i, j in enumerate(idx)}

    def c(j):
        return vec[pos[j]] if j in pos else 0.0
    sym = sum(abs(c(j)) for j in _SYMMETRIC) + abs(c(I_R) + c(I_L))
    anti = sum(abs(c(j)) for j in _ANTISYMMETRIC) + abs(c(I_R) - c(I_L))
    if sym + anti < 1e-9 * max(1e-300, float(np.abs(vec).max())):
        return "controller"
    if sym > 1e6 * anti:
        return "v"
    if anti > 1e6 * sym:
        return "omega"
    return "coupled"


def linearise(spec, *, speed_m_s: float, period_s: float | None = None, plant=None) -> LoopModel:
    """The engine's closed loop of ``spec`` (a :class:`ddmr.scenario.RunSpec`) at control
    period ``period_s`` [s] (default: the scenario's), linearised about a straight line at
    ``speed_m_s`` [m/s]; ``plant``: the real plant to use (default: the spec's, before any
    payload)."""
    plant = spec.plant if plant is None else plant
    T = float(spec.sim_kwargs["control_period_s"] if period_s is None else period_s)
    h0 = spec.sim_kwargs["control_period_s"] / spec.sim_kwargs["substeps"]
    substeps = max(1, int(math.ceil(T / h0 - 1e-9)))
    eng = EngineMap(spec, plant, T, speed_m_s, substeps)
    x = eng.z0.copy()
    with np.errstate(invalid="ignore", over="ignore"):      # beyond the robot's reach: Newton says so
        idx = _active(eng, x)
    converged = False
    for _ in range(30):                       # Newton on the fixed point of the map
        f = eng.step(x)
        r = f[idx] - x[idx]
        if np.abs(r).max() <= 1e-13 * max(1.0, float(np.abs(x[idx]).max())):
            converged = True
            break
        with np.errstate(invalid="ignore", over="ignore"):
            J = jacobian(eng.step, x, idx)
        if not np.all(np.isfinite(J)):
            break
        delta, *_ = np.linalg.lstsq(J - np.eye(len(idx)), -r, rcond=None)
        x[idx] += delta
        if not np.all(np.isfinite(x)):
            break
    if not converged and np.all(np.isfinite(x)):     # 30 iterations short of 1e-13: near enough?
        with np.errstate(invalid="ignore", over="ignore"):
            r = np.abs(eng.step(x)[idx] - x[idx]).max()
        converged = bool(r <= 1e-8 * max(1.0, float(np.abs(x[idx]).max())))
    if not converged:
        raise AnalysisError(_no_equilibrium(eng, plant, speed_m_s, x))
    eng.step(x)
    u = eng.command()
    saturated = _at_input_limit(u, plant)
    J = jacobian(eng.step, x, idx)
    coarse = jacobian(eng.step, x, idx, rel=1e-4)
    if np.abs(J - coarse).max() > 1e-3 * max(1.0, float(np.abs(J).max())):
        loop = spec.controller.velocity.name
        limited = _limited_near(eng, plant, x, idx, pole_labels(spec, eng.delay), rel=1e-4)
        if limited is not None and _smooth_unlimited(spec, plant, T, speed_m_s, substeps, x, idx):
            raise AnalysisError(f"controller.{loop}: at v = {speed_m_s:g} m/s {limited}, so the loop has no "
                                "linearisation there (saturation, not the law itself); analyse a lower --speed, "
                                "or lower the gains that drive the input to its limit")
        hint = {"smc": ": give it a boundary layer (controller.smc.boundary_layer_v, boundary_layer_w)",
                "sta": " (super-twisting's √|σ| sgn σ has an infinite slope at σ = 0)"}.get(loop, "")
        raise AnalysisError(f"controller.{loop}: the loop is not differentiable at its equilibrium, so it has no "
                            f"linearisation to analyse (a switching law){hint}")
    poles, vecs = np.linalg.eig(J)
    labels = pole_labels(spec, eng.delay)
    channels = [_classify(vecs[:, i], idx) for i in range(len(poles))]
    return LoopModel(T, float(speed_m_s), [labels[j] for j in idx], J, poles, channels, x, saturated)


def _at_input_limit(u: np.ndarray, plant) -> bool:
    """Whether a wheel input ``u`` sits at the supply (or the torque limit)."""
    return bool(np.any(np.abs(u) >= plant.input_limit * (1 - 1e-9)))


def _limits(eng: EngineMap, plant) -> str | None:
    """Which limiter acts at the engine's last :meth:`EngineMap.step`: the supply (or torque
    limit) on the wheel inputs, or the command limiter (``disturbances.limits``); ``None``."""
    from ...sim.engine import COLUMN
    if _at_input_limit(eng.command(), plant):
        unit = "V supply" if plant.is_dc else "N m torque limit"
        return f"the ±{plant.input_limit:g} {unit}"
    if eng.log[eng.k, COLUMN["command_limited"]] != 0.0:
        return "the command limiter (disturbances.limits)"
    return None


def _limited_near(eng: EngineMap, plant, x: np.ndarray, idx: list[int], labels: list[str], rel: float) -> str | None:
    """Where a limiter acts at the equilibrium ``x`` or within the perturbations of ``rel``
    that the differentiability check makes: a phrase naming it and where, or ``None``."""
    eng.step(x)
    u0 = eng.command()
    at = _limits(eng, plant)
    if at is not None:
        return f"the wheel inputs ({u0[0]:.4g}, {u0[1]:.4g}) sit at {at} at the linearisation point"
    for j in idx:
        for sign in (1.0, -1.0):
            xp = x.copy()
            xp[j] += sign * rel * max(1.0, abs(x[j]))
            eng.step(xp)
            what = _limits(eng, plant)
            if what is not None:
                return (f"{what} saturates the wheel inputs ({u0[0]:.4g}, {u0[1]:.4g} at the equilibrium) when "
                        f"{labels[j]} moves by {rel * max(1.0, abs(x[j])):.2g} from it: the limiter is active at "
                        "the linearisation point")
    return None


def _smooth_unlimited(spec, plant, T: float, speed_m_s: float, substeps: int, x: np.ndarray, idx: list[int]) -> bool:
    """Whether the loop is differentiable at ``x`` once the supply (or torque limit) is
    lifted, the real plant's and the one the controller believes in (its anti-windup
    saturates at it): then that limit, not the law, is what breaks the linearisation (a
    switching law such as a sliding mode without a boundary layer stays non-differentiable)."""
    def lifted(p):
        act = p.actuator
        if p.is_dc:
            act = dataclasses.replace(act, motor=dataclasses.replace(act.motor, supply_voltage_v=1e12))
        elif hasattr(act, "torque_limit_nm"):
            act = dataclasses.replace(act, torque_limit_nm=1e12)
        return dataclasses.replace(p, actuator=act)
    if not (plant.is_dc or hasattr(plant.actuator, "torque_limit_nm")):
        return True
    eng = EngineMap(dataclasses.replace(spec, nominal_plant=lifted(spec.nominal_plant)), lifted(plant), T,
                  speed_m_s, substeps)
    J = jacobian(eng.step, x, idx)
    coarse = jacobian(eng.step, x, idx, rel=1e-4)
    return bool(np.all(np.isfinite(J)) and np.abs(J - coarse).max() <= 1e-3 * max(1.0, float(np.abs(J).max())))


def _no_equilibrium(eng: EngineMap, plant, speed_m_s: float, x: np.ndarray) -> str:
    """Why the loop has no equilibrium at ``speed_m_s``: the inputs at their limit where
    Newton's iteration stopped (``x``, or the start where that is not finite), or not."""
    with np.errstate(all="ignore"):
        eng.step(x if np.all(np.isfinite(x)) else eng.z0.copy())
    what = _limits(eng, plant)
    from ...model.plant import STATE_BOUNDS
    if speed_m_s > STATE_BOUNDS[V]:
        why = f"beyond |v| = {STATE_BOUNDS[V]:g} m/s, where a run counts as diverged"
    else:
        why = f"its inputs saturate at {what}" if what is not None else "Newton's iteration diverged"
    return (f"--speed {speed_m_s:g}: no equilibrium of the loop at v = {speed_m_s:g} m/s, more than the robot can "
            f"hold ({why}); give a lower --speed")


def spectral_radius(m: LoopModel, channel: str | None = None) -> float:
    """``max |λ|`` of the poles (of one channel: ``"v"``, ``"omega"``; ``None``: all)."""
    sel = [abs(p) for p, c in zip(m.poles, m.channels) if channel is None or c == channel]
    return float(max(sel)) if sel else math.nan


def channel_radius(p: Pieces, channel: str) -> float:
    """ρ of the velocity loops' poles of one channel (by the symmetry of their eigenvectors
    over v, ω and the currents)."""
    vals, vecs = np.linalg.eig(p.A)
    return float(max((abs(vals[i]) for i in range(len(vals)) if inner_channel(vecs[:, i], p) == channel),
                     default=math.nan))


def inner_channel(vec, p: Pieces) -> str:
    # the first kept states are the plant's without the pose: v, ω (and i_R, i_L)
    n = sum(1 for k in p.keep if k < N_STATE)
    v, w = abs(vec[0]), abs(vec[1])
    i_sum = abs(vec[2] + vec[3]) if n >= 4 else 0.0
    i_dif = abs(vec[2] - vec[3]) if n >= 4 else 0.0
    sym, anti = v + i_sum, w + i_dif
    if sym + anti < 1e-9 * max(1e-300, float(np.abs(vec).max())):
        return "controller"
    return "v" if sym > 1e6 * anti else ("omega" if anti > 1e6 * sym else "coupled")
