"""From a validated :class:`Scenario` to the objects the simulator takes."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from ..control.tracking import TrackingController
from ..model.params import MotorParams, RobotParams, SupplyParams
from ..model.plant import Plant
from ..sim.disturbances import Disturbances
from ..sim.windows import MetricSettings
from .checks.step import MAX_SUBSTEPS, auto_substeps_problem, step_modes, substeps_needed, substeps_problem
from .errors import ScenarioError
from .model import Scenario, auto_duration_s


@dataclasses.dataclass(frozen=True, kw_only=True)
class RunSpec:
    """Everything :func:`ddmr.simulate` needs, built from a scenario."""

    plant: Plant
    nominal_plant: Plant
    controller: TrackingController
    trajectory: Any
    disturbances: Disturbances
    sim_kwargs: dict
    metrics: MetricSettings = MetricSettings()
    backend: Any = None          # MujocoSettings for [plant] model = "mujoco"
    log_plant: bool = False      # output.log = "plant": also log every integrator step

    def simulate(self, progress=None):
        """:func:`ddmr.simulate` of this run; ``progress(samples_done, samples_total)``."""
        from ..sim.engine import simulate
        return simulate(self.plant, self.controller, self.trajectory, nominal_plant=self.nominal_plant,
                        disturbances=self.disturbances, progress=progress, backend=self.backend,
                        log_plant=self.log_plant, **self.sim_kwargs)


def _guard(key: str, make):
    """Run ``make()``; a domain ValueError/TypeError becomes a ScenarioError naming ``key``."""
    try:
        return make()
    except (ValueError, TypeError, ArithmeticError) as exc:
        raise ScenarioError([f"{key}: {exc}"]) from None


def _velocity_loop(c):
    """The velocity loop of the scenario's ``[controller]``, from its section (the class's
    ``from_section`` where it has one)."""
    cls = c.loop_class
    values = c.loop_section().model_dump()
    return cls.from_section(values) if hasattr(cls, "from_section") else cls(**values)


def _substeps(s: Scenario, real: Plant, controller, trajectory, duration, dist) -> tuple[int, list[str]]:
    """``simulation.substeps`` resolved (``"auto"``: the fewest steps that resolve every mode
    of the real plant, :mod:`ddmr.scenario.checks`), and the problems with it (a number too
    small for the plant)."""
    sim = s.simulation
    try:
        modes = step_modes(real, dist.payloads, controller, loop=s.controller.loop_class.name,
                           continuous=sim.mode == "continuous", trajectory=trajectory, duration_s=duration)
    except ArithmeticError as exc:       # numbers at the edge of the floats (R = 1e-200 ...)
        return 1, [f"robot: these values give no finite plant constants (M_v = m + 2 I_w/R^2, ...): "
                   f"{exc}; check robot.wheel_radius_m and the masses and inertias"]
    if sim.substeps == "auto":
        problem = auto_substeps_problem(modes, sim.control_period_s, sim.integrator)
        n = substeps_needed(modes, sim.control_period_s, sim.integrator)
        return (min(n, MAX_SUBSTEPS) if problem else n), [problem] if problem else []
    problem = substeps_problem(sim.substeps, modes, sim.control_period_s, sim.integrator)
    return sim.substeps, [problem] if problem else []


def payload_time_problems(payloads, duration_s: float, control_period_s: float) -> list[str]:
    """One line per payload (``[[disturbances.payload]]`` entries) that would land at or after
    the end of a run of ``duration_s`` [s] (or after its last sample, at ``control_period_s``
    [s] each): the run would end before it, and drop it silently."""
    last = round(duration_s / control_period_s) * control_period_s      # the engine's last sample [s]
    out = []
    for j, p in enumerate(payloads):
        if p.mass_kg > 0 and (p.time_s >= duration_s or math.ceil(p.time_s / control_period_s - 1e-9)
                              > round(duration_s / control_period_s)):
            after = "at or after the end" if p.time_s >= duration_s else f"after the last sample ({last:.10g} s)"
            out.append(f"disturbances.payload[{j}].time_s: {p.time_s:g} s is {after} of the run "
                       f"(simulation.duration_s = {duration_s:g} s): it would never land; land it earlier, "
                       'lengthen simulation.duration_s or set it to "auto"')
    return out


def build(s: Scenario) -> RunSpec:
    """The plant (with any mismatch), the controller's model, controller, trajectory, disturbances."""
    robot = _guard("robot", lambda: RobotParams(**s.robot.model_dump()))
    motor = _guard("motors", lambda: MotorParams(**s.motors.params()))
    mis = s.disturbances.mismatch.model_dump()
    real_robot = _guard("disturbances.mismatch", lambda: RobotParams(
        **{k: v * mis[k] for k, v in s.robot.model_dump().items()}))
    real_motor = _guard("disturbances.mismatch", lambda: MotorParams(
        **{k: (None if v is None else v * mis[k]) for k, v in s.motors.params().items()}))
    supply = _guard("supply", lambda: SupplyParams(**s.supply.model_dump()))

    def plant_of(r, m):
        return Plant(robot=r, actuator=s.actuator.make(m, supply))

    nominal, real = plant_of(robot, motor), plant_of(real_robot, real_motor)
    controller = _guard("controller", lambda: TrackingController(
        kinematic=s.controller.tracking_class(**s.controller.tracking_section().model_dump()),
        velocity=_velocity_loop(s.controller)))
    _guard(f"controller.{s.controller.loop_class.name}", lambda: controller.consts(nominal))
    user = "velocity_loop" if not s.controller.loop_class.builtin else \
        "tracking" if not s.controller.tracking_class.builtin else None
    if user is not None:            # a user's law: compiled and run on one sample, as the engine will
        from ..control.user import check_law
        _guard(f"controller.{user}", lambda: check_law(controller, nominal, period_s=s.simulation.control_period_s))
    trajectory = _guard("trajectory", lambda: s.trajectory.make())
    dist = s.disturbances.runtime(s.simulation.seed)
    sim = s.simulation
    n_state = real.n_state
    pose = sim.initial_pose
    if pose == "path":              # the reference's own start: x_r, y_r, theta_r at t = 0
        pose = _guard("simulation.initial_pose", lambda: trajectory.sample(0.0)[:3].tolist())
    init = list(pose) + list(sim.initial_velocity) + [0.0] * (n_state - 5)
    duration = sim.duration_s
    if duration == "auto":          # validation resolves it; a model built without validation may not be
        if trajectory.end_time_s is None:
            raise ScenarioError(['simulation.duration_s: "auto" needs a trajectory that ends (kind = "waypoints")'])
        duration = auto_duration_s(trajectory.end_time_s, [p.time_s for p in dist.payloads if p.mass_kg > 0])[0]
    substeps, problems = _substeps(s, real, controller, trajectory, duration, dist)
    problems += payload_time_problems(s.disturbances.payload, duration, sim.control_period_s)
    kwargs = dict(duration_s=duration, control_period_s=sim.control_period_s,
                  substeps=substeps, mode=sim.mode, integrator=sim.integrator,
                  initial_state=init)
    if sim.mode == "sampled":
        limit, field = controller.sample_period_limit_s(named=True)
        if sim.control_period_s > limit * (1 + 1e-12):
            key = f"controller.{s.controller.loop_class.name}.{field}"
            unset = ", unset: sqrt(T_i T_d) of kp, ki, kd" if field == "tracking_time_s" and \
                s.controller.pid.tracking_time_s is None else ""
            problems.insert(0, f"simulation.control_period_s: {sim.control_period_s} s exceeds the controller's "
                               f"smallest filter time constant {limit:g} s ({key}{unset}); a sampled filter is "
                               f"then unstable: lower simulation.control_period_s or raise {key}")
    law = controller.kinematic
    timing = law.timing_problem(sim.control_period_s)
    if timing is not None:
        problems.append(f"controller.{law.section_key()}.{timing}")
    if law.single_run_only and s.plant.model == "mujoco":
        problems.append(f"controller.tracking: {law.name!r} plans in Python between the compiled segments and "
                        "cannot drive a MuJoCo plant: set plant.model = \"reduced\" or choose another tracking law")
    if problems:
        raise ScenarioError(problems)
    backend = _guard("plant", s.plant.settings)
    if backend is not None:
        period, step = sim.control_period_s, backend.timestep_s
        if abs(period / step - round(period / step)) > 1e-9 * (period / step):
            raise ScenarioError([f"plant.timestep_s: {step:g} s does not divide simulation.control_period_s "
                                 f"= {period:g} s into whole MuJoCo steps"])
    return RunSpec(plant=real, nominal_plant=nominal, controller=controller, trajectory=trajectory,
                   disturbances=dist, sim_kwargs=kwargs, metrics=MetricSettings(**s.metrics.model_dump()),
                   backend=backend, log_plant=s.output.log == "plant")
