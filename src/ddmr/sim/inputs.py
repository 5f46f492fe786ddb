"""What one run gives the kernels, for the single-run and the batch engine alike: the
reference on its grid, the initial state, the payload phases and the landing jumps, the
controller's constants; and the one check of a run's settings."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..control.tracking import N_CTRL_STATE, ControllerConsts, TrackingController
from ..model.dynamics import inertia_matrix
from ..model.params import Payload
from ..model.plant import N_STATE, OMEGA, V, Plant, PlantConsts
from ..trajectory.base import Trajectory
from .disturbances import N_NOISE, Disturbances
from .integrators import get_integrator
from .kernels import kernels
from .signals import MAX_SAMPLES, MODES


def check_positive(name, value):
    """``ValueError`` naming ``name`` unless ``value`` is a finite number > 0 (not a bool)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
        raise ValueError(f"`{name}` must be finite and > 0, got {value!r}.")


class CheckedRun(NamedTuple):
    """A run's settings, checked (:func:`check_run`)."""

    tableau: object           # the integrator's Butcher tableau
    disturbances: Disturbances
    payloads: tuple           # the disturbances' payloads and the ``payload`` argument
    nominal: Plant            # the controller's model
    n_steps: int              # control samples after the first
    initial_state: np.ndarray | None


def check_run(plant: Plant, controller: TrackingController, trajectory: Trajectory, *, duration_s: float,
              control_period_s: float, substeps: int, mode: str, integrator: str, payload=None,
              disturbances: Disturbances | None = None, initial_state=None, nominal_plant: Plant | None = None,
              backend=None) -> CheckedRun:
    """The one check of a run's settings, for :func:`ddmr.simulate` and every run of
    :func:`ddmr.sim.batch.simulate_batch` (the arguments of :func:`ddmr.simulate`): a
    ``TypeError`` or ``ValueError`` naming the argument and its value."""
    if not isinstance(plant, Plant):
        raise TypeError(f"`plant` must be a Plant, got {type(plant).__name__}.")
    if not isinstance(controller, TrackingController):
        raise TypeError(f"`controller` must be a TrackingController, got {type(controller).__name__}.")
    if not isinstance(trajectory, Trajectory):
        raise TypeError(f"`trajectory` must be a Trajectory, got {type(trajectory).__name__}.")
    check_positive("duration_s", duration_s)
    check_positive("control_period_s", control_period_s)
    if control_period_s > duration_s:
        raise ValueError(f"`control_period_s` must be <= `duration_s`, got "
                         f"control_period_s={control_period_s}, duration_s={duration_s}.")
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise ValueError(f"`substeps` must be an integer >= 1, got {substeps!r}.")
    if mode not in MODES:
        raise ValueError(f"`mode` must be one of {MODES}, got {mode!r}.")
    tab = get_integrator(integrator)
    limit, field = controller.sample_period_limit_s(named=True)
    if mode == "sampled" and control_period_s > limit * (1 + 1e-12):
        raise ValueError(
            f"`control_period_s`={control_period_s} exceeds the controller's smallest filter "
            f"time constant {limit} s (`{field}` of the velocity loop); a sampled (forward-Euler) "
            f"filter is then unstable. Lower `control_period_s` or raise `{field}`.")
    if payload is not None and not isinstance(payload, Payload):
        raise TypeError(f"`payload` must be a Payload, got {type(payload).__name__}.")
    dist = Disturbances() if disturbances is None else disturbances
    if not isinstance(dist, Disturbances):
        raise TypeError(f"`disturbances` must be Disturbances, got {type(dist).__name__}.")
    if backend is not None and mode != "sampled":
        raise ValueError("a MuJoCo plant (`backend`) needs mode='sampled', got mode='continuous'.")
    if mode == "continuous" and plant.actuator.transport_delay_s > 0.0:
        raise ValueError(f"an actuator with a transport delay (`transport_delay_s`={plant.actuator.transport_delay_s}) "
                         "needs mode='sampled', got mode='continuous'.")
    if mode == "continuous" and dist.needs_sampled_mode:
        raise ValueError(f"`disturbances` {', '.join(dist.needs_sampled_mode)} need mode='sampled', "
                         "got mode='continuous'.")
    payloads = dist.payloads + ((payload,) if payload is not None else ())
    nominal = plant if nominal_plant is None else nominal_plant
    if nominal.actuator.kind != plant.actuator.kind:
        raise ValueError("`nominal_plant` must have the same actuator kind as `plant`.")

    n_steps = int(round(duration_s / control_period_s))
    if n_steps > MAX_SAMPLES:
        raise ValueError(f"`duration_s`={duration_s} at `control_period_s`={control_period_s} is "
                         f"{n_steps:,} samples, more than {MAX_SAMPLES:,}; shorten the run or "
                         "lengthen the control period.")
    init = None
    if initial_state is not None:
        init = np.asarray(initial_state, dtype=float)
        if init.shape != (plant.n_state,) or not np.all(np.isfinite(init)):
            raise ValueError(f"`initial_state` must be {plant.n_state} finite values "
                             f"{plant.state_labels}, got {initial_state!r}.")
    return CheckedRun(tab, dist, payloads, nominal, n_steps, init)


def reference_grid(trajectory: Trajectory, n_steps: int, substeps: int, h: float, continuous: bool):
    """The reference where the controller needs it, and the row stride of one control period.

    Continuous mode needs every half integrator step (the RK stages); sampled mode only the
    sample instants. Both compute each time as ``index * (h/2)`` on the half-step grid, so
    a sample instant gets the same float in either mode.
    """
    if continuous:
        return trajectory.sample(np.arange(2 * n_steps * substeps + 1) * (h / 2.0)), 2 * substeps
    return trajectory.sample((np.arange(n_steps + 1) * (2 * substeps)) * (h / 2.0)), 1


class RunInputs(NamedTuple):
    """What the kernel needs of one run besides the shared reference and timing."""

    z0: np.ndarray            # (N_STATE + N_CTRL_STATE,) plant and controller state at t = 0
    phases: np.ndarray        # (P, len(PlantConsts._fields)) plant constants of each payload phase
    phase_steps: np.ndarray   # (P,) control step at which each phase starts
    jumps: np.ndarray         # (P, 4) row-major J, (v, ω) -> J (v, ω) as each phase starts (a landing)
    plants: list              # the Plant of each phase
    pn: PlantConsts           # the controller's (nominal) model
    cc: ControllerConsts
    noise_std: np.ndarray     # (N_NOISE,) measurement noise standard deviations
    noise_seed: int
    delay: int                # whole control periods of actuation delay (the disturbance's and the actuator's)
    timing: np.ndarray        # (3,) [actuation fraction, whole measurement periods, measurement fraction]


def run_inputs(plant: Plant, nominal: Plant, controller: TrackingController, dist: Disturbances,
               payloads, initial_state, ref0, period: float, n_steps: int | None = None) -> RunInputs:
    """The per-run inputs of :func:`run_kernel`, for the single-run and the batch engine alike.
    The delays (:meth:`Disturbances.timing`, with the actuator's transport delay) are capped
    at ``n_steps + 1`` periods, the most a run of ``n_steps`` can see."""
    phase_steps, plants, jumps = payload_phases(plant, payloads, period)
    cc = controller.consts(nominal, limits=dist.limits, period_s=period)
    z0 = np.zeros(N_STATE + N_CTRL_STATE)
    if initial_state is not None:
        z0[: plant.n_state] = initial_state
    j = jumps[0]                    # a payload dropped at t = 0 onto a moving robot (as land())
    z0[V], z0[OMEGA] = j[0] * z0[V] + j[1] * z0[OMEGA], j[2] * z0[V] + j[3] * z0[OMEGA]
    # through the kernels: a user's loop must never reach a cached dispatcher (ddmr.sim.kernels)
    kernels(cc)["controller_init"](z0[:N_STATE], ref0, cc, z0[N_STATE:])
    noise = dist.noise
    delay, timing = dist.timing(period, plant.actuator.transport_delay_s)
    if n_steps is not None:
        delay = min(delay, n_steps + 1)
        timing[1] = min(timing[1], n_steps + 1)
    return RunInputs(z0=z0, phases=np.array([p.consts() for p in plants], dtype=float),
                     phase_steps=np.array(phase_steps, dtype=np.int64), jumps=np.array(jumps, dtype=float),
                     plants=plants, pn=nominal.consts(), cc=cc,
                     noise_std=np.array(noise.std if noise is not None else (0.0,) * N_NOISE, dtype=float),
                     noise_seed=noise.seed if noise is not None else 0, delay=delay, timing=timing)


def payload_phases(plant: Plant, payloads, period: float):
    """Control steps at which the plant changes, the plant from each on (in time order), and
    the row-major 2 × 2 matrix ``J`` with ``(v⁺, ω⁺) = J (v⁻, ω⁻)`` as each starts: ``M'⁻¹ M``
    for a payload landing from rest (the generalized momentum ``M (v, ω)`` conserved,
    :class:`ddmr.model.Payload`; ``(M_v/M_v', M_ω/M_ω')`` on the diagonal when the centres of
    mass stay on the x axis), the identity otherwise."""
    eye = [1.0, 0.0, 0.0, 1.0]
    steps, plants, jumps = [0], [plant], [eye]
    for p in sorted(payloads, key=lambda p: p.time_s):
        if p.mass_kg == 0.0:
            continue
        k = int(math.ceil(p.time_s / period - 1e-9))
        before = plant
        plant = plant.with_payload(p.mass_kg, p.offset_m, p.lateral_offset_m, p.inertia_kgm2)
        jump = landing_jump(before, plant) if p.landing == "at_rest" and plant.actuator.landing_jumps else eye
        if k == steps[-1]:
            plants[-1] = plant
            a, b = jump, jumps[-1]          # the two landings one after the other: J_new J_old
            jumps[-1] = [a[0] * b[0] + a[1] * b[2], a[0] * b[1] + a[1] * b[3],
                         a[2] * b[0] + a[3] * b[2], a[2] * b[1] + a[3] * b[3]]
        else:
            steps.append(k)
            plants.append(plant)
            jumps.append(jump)
    return steps, plants, jumps


def landing_jump(before: Plant, after: Plant) -> list[float]:
    """``M'⁻¹ M`` row-major (4,): the velocities after a landing from rest (momentum conserved)."""
    m0, m1 = (inertia_matrix(p.robot, p.motor) for p in (before, after))
    if m0[0][1] == 0.0 and m1[0][1] == 0.0:            # diagonal: the ratios, as they always were
        return [m0[0][0] / m1[0][0], 0.0, 0.0, m0[1][1] / m1[1][1]]
    j = np.linalg.solve(np.array(m1), np.array(m0))
    return [float(j[0, 0]), float(j[0, 1]), float(j[1, 0]), float(j[1, 1])]
