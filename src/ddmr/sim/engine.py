"""The simulator: a sampled (zero-order hold) or continuous-time controller on the plant.

* ``mode="sampled"`` (default): the controller runs every ``control_period_s`` on the
  measured state; its command is held over the period while the plant is integrated in
  ``substeps`` fixed steps; the controller's own states advance by forward Euler.
* ``mode="continuous"``: controller and plant form one ODE, the controller evaluated at
  every integrator stage (as Simulink's continuous blocks are); ``control_period_s`` is
  then only the logging interval, and the step is ``control_period_s / substeps``.

The loop is compiled (numba). Everything is logged once per control period.
"""

from __future__ import annotations

import contextlib
import math
import time

import numpy as np

from .. import __version__
from .._jit import compile_notice
from ..control.tracking import N_CTRL_STATE, TrackingController
from ..model.params import Payload
from ..model.plant import I_R, N_MEASURED, N_STATE, OMEGA, STATE_BOUNDS, TOTAL_LABELS, V, Plant
from ..trajectory.base import Trajectory
from .bundles import Carry, Clock, Phases, Sensing
from .disturbances import N_NOISE, Disturbances
from .inputs import check_run, payload_phases, reference_grid, run_inputs  # noqa: F401
from .kernels import kernels
from .open_loop import replay  # noqa: F401
from .result import SimResult, Status
from .sample import COLUMN, LOG_LABELS, draw_noise, measured, plant_step  # noqa: F401
from .signals import (CONTROL_PERIOD_S, DURATION_S, ENERGY_SIGNALS, FINE_LABELS, FINE_UNITS, MAX_SAMPLES, MODES,  # noqa: F401
                      SIGNAL_UNITS)

_PROGRESS_SAMPLES = 100_000  # samples between two progress reports
V_MAX_M_S, OMEGA_MAX_RAD_S, CURRENT_MAX_A = STATE_BOUNDS[V], STATE_BOUNDS[OMEGA], STATE_BOUNDS[I_R]


def _segments(k, planner, run_segment, carry, ref, clock, tab, run, sensing, segment, fine, log, progress) -> int:
    """The compiled segments of one run from sample ``k`` (the planner called between them);
    returns what :func:`run_kernel` returns."""
    z, noise, n_steps, phases = carry.z, sensing.noise, clock.n_steps, Phases(run.phases, run.phase_steps, run.jumps)
    reported = 0
    while True:
        if planner is not None and k > 0:
            planner.fill(k, z[:3] + noise[k, :3], z[3:5] + noise[k, 3:5], ref, clock.ref_step, clock.period)
        rows = run_segment(carry, ref, clock, tab, phases, run.pn, run.cc, sensing, fine, log, k, k + segment)
        done = rows < 0 or rows > n_steps
        if progress is not None and (done or rows - reported >= _PROGRESS_SAMPLES):
            reported = abs(rows) if done else rows
            progress(reported, n_steps + 1)
        if done:
            break
        k = rows
    return rows


def simulate(plant: Plant, controller: TrackingController, trajectory: Trajectory, *,
             duration_s: float = DURATION_S, control_period_s: float = CONTROL_PERIOD_S, substeps: int = 4,
             mode: str = "sampled", integrator: str = "rk4", payload: Payload | None = None,
             disturbances: Disturbances | None = None, initial_state=None,
             nominal_plant: Plant | None = None, progress=None, backend=None,
             log_plant: bool = False) -> SimResult:
    """Simulate the closed loop.

    Parameters
    ----------
    plant : Plant
        The real robot and actuators (before any payload).
    controller : TrackingController
        A tracking law (KBBC by default) and a velocity loop.
    trajectory : Trajectory
        The reference.
    duration_s : float
        Simulated time [s] (rounded to whole control periods).
    control_period_s : float
        Sample period of the controller [s] (default 1 ms, 1 kHz); the logging interval.
    substeps : int
        Integrator steps per control period (default 4: a 0.25 ms RK4 step against the
        motors' 0.9 ms electrical time constant; at 0.5 ms RK4's error on that mode is
        already ~1e-3 per step, see ``tests/sim/test_sampled_stability.py``).
    mode : {"sampled", "continuous"}
        Zero-order-hold digital controller, or controller evaluated at every stage.
    integrator : str
        A key of :data:`ddmr.sim.integrators.INTEGRATORS` (default ``"rk4"``).
    payload : Payload, optional
        Mass put on the chassis at ``payload.time_s`` (applied at the first control
        sample at or after it); the controller is not told. Shorthand for one entry of
        ``disturbances.payloads``.
    disturbances : Disturbances, optional
        Payloads, measurement noise, encoders, delay, command limits. All but payloads
        need ``mode="sampled"``.
    initial_state : array_like, optional
        ``plant.n_state`` values; default: at rest at the origin, heading 0.
    nominal_plant : Plant, optional
        The model the controller believes (default: ``plant``).
    progress : callable, optional
        ``progress(samples_done, samples_total)``, called every 100,000 samples or so
        (the numbers are the same with or without it).
    backend : MujocoSettings, optional
        A plant stepped in Python instead of the compiled reduced model: anything with
        ``make(plant)`` returning a stepper of the protocol of :mod:`ddmr.sim.stepped`, e.g.
        :class:`ddmr.model.mujoco_plant.MujocoSettings` (wheels on ground contacts with
        friction, the same DC motors); sampled mode only, single runs only; ``substeps`` and
        ``integrator`` are then unused.
    log_plant : bool
        Also log the plant at every integrator step (:data:`FINE_LABELS`), into
        ``result.meta["plant_log"]`` (``{label: array}``): what happens between the control
        samples (at 50 Hz the current settles within a period). Not with ``backend``.

    Returns
    -------
    SimResult
        ``status`` is ``Status.DIVERGED`` if the state blew up; the log stops there.

    Examples
    --------
    >>> from ddmr.control import make_controller
    >>> from ddmr.trajectory import SineThenLine
    >>> r = simulate(Plant(), make_controller("pid", "tuned"), SineThenLine(), duration_s=1.0)
    >>> r.ok, r.t_s.shape
    (True, (1001,))
    """
    run = check_run(plant, controller, trajectory, duration_s=duration_s, control_period_s=control_period_s,
                    substeps=substeps, mode=mode, integrator=integrator, payload=payload,
                    disturbances=disturbances, initial_state=initial_state, nominal_plant=nominal_plant,
                    backend=backend)
    tab, dist, payloads, nominal, n_steps, init = run
    h = control_period_s / substeps
    ref, ref_step = reference_grid(trajectory, n_steps, substeps, h, mode == "continuous")
    planner = controller.kinematic.planner(nominal, trajectory, float(control_period_s), n_steps)
    if planner is not None and backend is not None:
        raise ValueError(f"tracking {controller.kinematic.name!r} plans in Python between the compiled "
                         "segments and cannot drive a MuJoCo plant (`backend`); use the reduced model.")
    noise = np.zeros((n_steps + 1, N_NOISE))
    if dist.noise is not None and sum(dist.noise.std) > 0.0:
        draw_noise(np.array(dist.noise.std, dtype=float), dist.noise.seed, noise)
    wall = time.perf_counter()
    if planner is not None:         # the plan rides in extra columns of the reference
        ref = np.hstack([ref, np.zeros((ref.shape[0], len(planner.columns)))])
        s0 = np.zeros(N_STATE)
        if initial_state is not None:
            s0[: plant.n_state] = init
        planner.fill(0, s0[:3] + noise[0, :3], s0[3:5] + noise[0, 3:5], ref, ref_step, float(control_period_s))
    run = run_inputs(plant, nominal, controller, dist, payloads, initial_state, ref[0],
                     float(control_period_s), n_steps)
    z = run.z0.copy()
    log = np.empty((n_steps + 1, len(LOG_LABELS)))
    delay, timing = run.delay, run.timing
    if planner is not None and (timing[1] > 0 or timing[2] > 0):
        raise ValueError(f"tracking {controller.kinematic.name!r} plans from the present state: it cannot take a "
                         "measurement delay (`disturbances.measurement_delay_s`)")
    if backend is not None and (timing[0] > 0 or timing[1] > 0 or timing[2] > 0):
        raise ValueError("a MuJoCo plant (`backend`) takes whole samples of actuation delay only "
                         "(`disturbances.delay_samples`), not `delay_s` or `measurement_delay_s`")
    mbuf = np.empty((int(timing[1]) + 2, N_MEASURED))       # as measurement_buffer: the initial state
    mbuf[:] = z[:N_MEASURED]
    carry = Carry(z, np.zeros(2), np.zeros((delay + 2, 2)), mbuf)
    clock = Clock(n_steps, substeps, float(control_period_s), mode == "continuous", ref_step)
    sensing = Sensing(noise, int(dist.encoder_counts_per_rev or 0), delay, timing)
    if log_plant and backend is not None:
        raise ValueError("`log_plant` logs the reduced model's integrator steps; a MuJoCo plant (`backend`) has none")
    n_fine = n_steps * substeps + 1 if log_plant else 1
    if n_fine > MAX_SAMPLES:
        raise ValueError(f"`log_plant`: {n_fine:,} integrator steps to log ({n_steps:,} samples x {substeps} "
                         f"substeps), more than {MAX_SAMPLES:,}; shorten the run or log the samples only")
    fine = np.zeros((n_fine, len(FINE_LABELS)))
    if planner is not None:
        segment = planner.every
    else:
        segment = n_steps + 1 if progress is None else max(1, _PROGRESS_SAMPLES)
    kern = kernels(run.cc)
    run_segment = kern["run_segment"]
    k = 0
    if backend is not None:
        from .stepped import run_stepped
        stepper = backend.make(plant)
        rows = run_stepped(stepper, run.plants, z, ref, n_steps, float(control_period_s), run.phase_steps,
                           run.jumps, run.pn, run.cc, noise, int(dist.encoder_counts_per_rev or 0), delay, log,
                           kern["controller_eval"])
        stepper_meta = dict(model=type(stepper).__name__, slip_m=float(stepper.slip_m()))
        k = None
    notice = compile_notice(run_segment) if k is not None else contextlib.nullcontext()
    with notice:
        rows = _segments(k, planner, run_segment, carry, ref, clock, tab, run, sensing, segment, fine, log,
                         progress) if k is not None else rows
    wall = time.perf_counter() - wall
    status = Status.OK if rows > 0 else Status.DIVERGED
    divergence = None if rows > 0 else divergence_cause(z, log, abs(rows), controller)
    log = log[:abs(rows)]
    columns = np.ascontiguousarray(log.T)          # one signal per row, contiguous
    signals = dict(zip(LOG_LABELS, columns))
    # the totals at the last sample the metrics read (the one before a divergence's blow-up row)
    last = len(log) - 1 if rows > 0 else len(log) - 2
    totals = {name: float(log[last, COLUMN[name]]) if last >= 0 else math.nan for name in TOTAL_LABELS}
    for name in TOTAL_LABELS:
        if name not in ENERGY_SIGNALS:
            del signals[name]
    if not plant.is_dc:
        del signals["i_R"], signals["i_L"]
    _derived_signals(signals, plant, run.plants, run.phase_steps)
    meta = dict(plant=plant, controller=controller, trajectory=trajectory, mode=mode,
                control_period_s=control_period_s, substeps=substeps, integrator=integrator,
                payload=payloads[0] if payloads else None, payloads=payloads, disturbances=dist,
                duration_s=n_steps * control_period_s, wall_time_s=wall,
                ddmr_version=__version__, nominal_plant=nominal,
                landing_steps=tuple(int(k) for k in run.phase_steps[1:]),
                backend=None if backend is None else stepper_meta,
                planner=None if planner is None else planner.stats(), divergence=divergence, totals=totals,
                plant_log=None if not log_plant else _plant_log(fine, rows, substeps, plant))
    return SimResult(t_s=signals["t"], signals=signals, status=status, meta=meta,
                     diverged_at_s=None if status is Status.OK else float(signals["t"][-1]))


def _plant_log(fine, rows: int, substeps: int, plant: Plant) -> dict:
    """The plant-rate log as ``{label: array}``, up to the last good sample (a run that
    diverged stops at the sample before its blow-up); no currents for ideal drives."""
    last = (abs(rows) - (1 if rows > 0 else 2)) * substeps + 1
    cols = np.ascontiguousarray(fine[:max(last, 1)].T)
    out = dict(zip(FINE_LABELS, cols))
    if not plant.is_dc:
        for name in ("i_R", "i_L", "power"):
            del out[name]
    return out


def divergence_cause(z, log, rows: int, controller: TrackingController) -> dict:
    """What a run that diverged ran into, for its reason (``SimResult.meta["divergence"]``):
    ``t_s``, the time its state was found bad (the log's last row, ``rows - 1``); ``state``,
    the entries of the kernel state ``z`` that are not finite or beyond their bound
    (:data:`STATE_BOUNDS`), plant first, then the controller's slots (the velocity loop's
    by their names, ``LOOP.SLOT``), each ``[label, value]``; ``command``, the commands of the
    last sample (``v_c, ω_c`` of the tracking law, the wheel inputs) that are not finite, at
    ``command_t_s``."""
    from ..model.plant import KERNEL_STATE
    loop = type(controller.velocity)
    slots = [f"{loop.name}.{n}" for n in getattr(loop, "state", ())][:N_CTRL_STATE - 2]
    labels = slots + [f"controller[{j}]" for j in range(len(slots), N_CTRL_STATE - 2)] + ["v_c previous",
                                                                                         "omega_c previous"]
    bad = [[var.label, float(z[j])] for j, var in enumerate(KERNEL_STATE)
           if not (math.isfinite(z[j]) and abs(z[j]) <= var.bound)]
    bad += [[label, float(z[N_STATE + j])] for j, label in enumerate(labels) if not math.isfinite(z[N_STATE + j])]
    last = log[rows - 2] if rows >= 2 else None
    command = [] if last is None else [[n, float(last[COLUMN[n]])] for n in ("v_c", "omega_c", "u_R", "u_L")
                                       if not math.isfinite(last[COLUMN[n]])]
    return dict(t_s=float(log[rows - 1, 0]), state=bad, command=command,
                command_t_s=None if last is None else float(last[0]))


def _derived_signals(sig, plant, plants, phase_steps):
    sig["ex_world"] = sig["x_r"] - sig["x"]
    sig["ey_world"] = sig["y_r"] - sig["y"]
    # sqrt, not hypot: the very operations of the batch engine's (vectorised) metrics
    sig["position_error"] = np.sqrt(sig["ex_world"] * sig["ex_world"] + sig["ey_world"] * sig["ey_world"])
    if plant.is_dc:
        # the mean electrical power over each hold interval [t_k, t_k+1): the energy state's own
        # increments (so that Σ power T is the electrical energy, however fast the current moves
        # within a period); the last sample repeats the one before
        e = sig["electrical_energy"]
        power = np.empty(e.shape)
        if e.size > 1:
            power[:-1] = np.diff(e) / (sig["t"][1] - sig["t"][0])
            power[-1] = power[-2]
        else:
            power[:] = 0.0
        sig["power"] = power
    mass = np.empty(sig["t"].shape)
    for k, p in zip(phase_steps, plants):
        mass[k:] = p.robot.total_mass_kg
    sig["mass"] = mass
