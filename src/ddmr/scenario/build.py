"""From a validated :class:`Scenario` to the objects the simulator takes."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from ..control.backstepping import Backstepping
from ..control.pid import PIDGains, PIDVelocity
from ..control.sliding_mode import SlidingModeVelocity
from ..control.tracking import TrackingController
from ..model.params import MotorParams, Payload, RobotParams
from ..model.plant import DCMotors, IdealTorque, Plant
from ..sim.disturbances import CommandLimits, Disturbances, MeasurementNoise
from ..trajectory import Circle, FigureEight, Line, SineThenLine, Waypoints
from .model import Scenario


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """Everything :func:`ddmr.simulate` needs, built from a scenario."""

    plant: Plant
    nominal_plant: Plant
    controller: TrackingController
    trajectory: Any
    disturbances: Disturbances
    sim_kwargs: dict

    def simulate(self, progress=None):
        """:func:`ddmr.simulate` of this run; ``progress(samples_done, samples_total)``."""
        from ..sim.engine import simulate
        return simulate(self.plant, self.controller, self.trajectory, nominal_plant=self.nominal_plant,
                        disturbances=self.disturbances, progress=progress, **self.sim_kwargs)


def _guard(key: str, make):
    """Run ``make()``; a domain ValueError/TypeError becomes a ScenarioError naming ``key``."""
    from .load import ScenarioError
    try:
        return make()
    except (ValueError, TypeError, ArithmeticError) as exc:
        raise ScenarioError([f"{key}: {exc}"]) from None


def _trajectory(t):
    args = t.model_dump(exclude={"kind"})
    if t.kind == "waypoints":
        return Waypoints(points_m=np.array(t.points_m, dtype=float), speed_m_s=t.speed_m_s)
    return {"sine_then_line": SineThenLine, "line": Line, "circle": Circle,
            "figure_eight": FigureEight}[t.kind](**args)


def _velocity_loop(c):
    if c.velocity_loop == "pid":
        p = c.pid
        linear = PIDGains(kp=p.kp, ki=p.ki, kd=p.kd)
        angular = linear if p.angular is None else PIDGains(**p.angular.model_dump())
        return PIDVelocity(linear=linear, angular=angular, derivative_filter_s=p.derivative_filter_s,
                           anti_windup=p.anti_windup, tracking_time_s=p.tracking_time_s)
    return SlidingModeVelocity(**c.smc.model_dump())


def build(s: Scenario) -> RunSpec:
    """The plant (with any mismatch), the controller's model, controller, trajectory, disturbances."""
    robot = _guard("robot", lambda: RobotParams(**s.robot.model_dump()))
    motor = _guard("motors", lambda: MotorParams(**s.motors.model_dump()))
    mis = s.disturbances.mismatch.model_dump()
    real_robot = _guard("disturbances.mismatch", lambda: RobotParams(
        **{k: v * mis[k] for k, v in s.robot.model_dump().items()}))
    real_motor = _guard("disturbances.mismatch", lambda: MotorParams(
        **{k: v * mis[k] for k, v in s.motors.model_dump().items()}))

    def plant_of(r, m):
        if s.actuator.kind == "dc":
            return Plant(robot=r, actuator=DCMotors(motor=m))
        return Plant(robot=r, actuator=IdealTorque(torque_limit_nm=s.actuator.torque_limit_nm))

    nominal, real = plant_of(robot, motor), plant_of(real_robot, real_motor)
    controller = _guard("controller", lambda: TrackingController(
        kinematic=Backstepping(**s.controller.kinematic.model_dump()),
        velocity=_velocity_loop(s.controller)))
    _guard(f"controller.{s.controller.velocity_loop}", lambda: controller.consts(nominal))
    trajectory = _guard("trajectory", lambda: _trajectory(s.trajectory))
    d = s.disturbances
    noise = None
    if d.noise is not None:
        n = d.noise.model_dump()
        n["seed"] = s.simulation.seed if n["seed"] is None else n["seed"]
        noise = MeasurementNoise(**n)
    limits = None
    if d.limits is not None:
        lim = d.limits
        inf = lambda v: math.inf if v is None else v  # noqa: E731
        limits = CommandLimits(linear_x_max_velocity=inf(lim.linear.x.max_velocity),
                               linear_x_max_acceleration=inf(lim.linear.x.max_acceleration),
                               angular_z_max_velocity=inf(lim.angular.z.max_velocity),
                               angular_z_max_acceleration=inf(lim.angular.z.max_acceleration),
                               wheel_max_velocity=inf(lim.wheel.max_velocity))
    dist = Disturbances(payloads=tuple(Payload(**p.model_dump()) for p in d.payload), noise=noise,
                        encoder_counts_per_rev=None if d.encoder is None else d.encoder.counts_per_rev,
                        delay_samples=d.control_delay_samples, limits=limits)
    sim = s.simulation
    n_state = real.n_state
    init = list(sim.initial_pose) + list(sim.initial_velocity) + [0.0] * (n_state - 5)
    kwargs = dict(duration_s=sim.duration_s, control_period_s=sim.control_period_s,
                  substeps=sim.substeps, mode=sim.mode, integrator=sim.integrator,
                  initial_state=init)
    if sim.mode == "sampled":
        limit = controller.sample_period_limit_s()
        if sim.control_period_s > limit * (1 + 1e-12):
            from .load import ScenarioError
            raise ScenarioError([f"simulation.control_period_s: {sim.control_period_s} s exceeds the "
                                 f"controller's smallest filter time constant {limit} s; a sampled "
                                 "filter is then unstable"])
    return RunSpec(real, nominal, controller, trajectory, dist, kwargs)
