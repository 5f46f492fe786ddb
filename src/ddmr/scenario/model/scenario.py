"""The whole scenario file: its sections, and the checks between them."""

from __future__ import annotations

from pydantic import Field, ValidationInfo, model_validator

from ...model.actuator import ACTUATORS

from .controller import Controller
from .disturbances import Disturbances
from .sections import Actuator, Motors, PlantModel, Robot, Section, Supply
from .simulation import Metrics, Output, Simulation, auto_duration_s
from .trajectory import SineThenLineTrajectory, Trajectory


class Scenario(Section):
    """One run of ddmr."""

    name: str = Field("", description="a short name for reports")
    description: str = Field("", description="free text")
    robot: Robot = Robot()
    motors: Motors = Motors()
    supply: Supply = Supply()
    actuator: Actuator = Actuator()
    plant: PlantModel = PlantModel()
    trajectory: Trajectory = Field(default_factory=lambda: SineThenLineTrajectory(kind="sine_then_line"))
    controller: Controller = Controller()
    disturbances: Disturbances = Disturbances()
    simulation: Simulation = Simulation()
    metrics: Metrics = Metrics()
    output: Output = Output()

    @model_validator(mode="after")
    def _auto_duration(self, info: ValidationInfo):
        """``simulation.duration_s = "auto"``: the trajectory's end (or the last payload landing,
        if later) plus ``AUTO_SETTLING_S``."""
        sim = self.simulation
        if sim.duration_s != "auto":
            return self
        end_time = getattr(self.trajectory, "end_time_s", None)
        if end_time is None and "trajectory" not in self.model_fields_set \
                and (info.context or {}).get("trajectory_dropped"):
            # the user's [trajectory] has its own problems, already reported: the default
            # duration stands in (so that the other checks still run), unreported
            default = Simulation.model_fields["duration_s"].default
            object.__setattr__(self, "simulation", sim.model_copy(update={"duration_s": default}))
            return self
        if end_time is None:
            which = (f"trajectory.kind = {self.trajectory.kind!r}" if "trajectory" in self.model_fields_set
                     else f"without a valid [trajectory], the default ({self.trajectory.kind!r})")
            raise ValueError(f'simulation.duration_s: "auto" needs a trajectory that ends (kind = "waypoints"); '
                             f'{which} never ends: give the duration in seconds')
        try:
            end = end_time()
        except ValueError:
            return self              # the trajectory's own problem, reported when it is built
        duration, how = auto_duration_s(end, [p.time_s for p in self.disturbances.payload if p.mass_kg > 0])
        Simulation.check_timing(duration, sim.control_period_s, auto=how)
        object.__setattr__(self, "simulation", sim.model_copy(update={"duration_s": duration}))
        return self

    @model_validator(mode="after")
    def _sampled_only(self):
        d, sampled = self.disturbances, self.simulation.mode == "sampled"
        if not sampled:
            # the engine's own test (Disturbances.needs_sampled_mode), in the scenario's keys
            bad = [d.SAMPLED_ONLY_KEYS[k] for k in d.runtime(self.simulation.seed).needs_sampled_mode]
            if bad:
                raise ValueError(f"{', '.join(bad)}: only a sampled controller has these; "
                                 "set simulation.mode = 'sampled' (got 'continuous')")
        if self.plant.model == "mujoco" and not sampled:
            raise ValueError("plant.model: 'mujoco' needs simulation.mode = 'sampled' (got 'continuous')")
        ideal = self.controller.velocity_loop == "none"
        wheels = [name for name, cls in ACTUATORS.items() if cls.takes_wheel_speeds]
        if ideal != (self.actuator.kind in wheels):
            kinds = " or ".join(f"\"{k}\"" for k in wheels)
            raise ValueError("controller.velocity_loop: 'none' (ideal velocity tracking) needs actuator.kind = "
                             f"{kinds} (velocity-controlled wheels), and actuator.kind = {kinds} needs velocity_loop = "
                             f"'none' (got velocity_loop = {self.controller.velocity_loop!r}, "
                             f"actuator.kind = {self.actuator.kind!r})")
        if not sampled and self.actuator.kind == "velocity_lag" and self.actuator.transport_delay_s > 0:
            raise ValueError("actuator.transport_delay_s: only a sampled controller has a delay; set simulation.mode = "
                             f"'sampled' (got 'continuous', transport_delay_s = {self.actuator.transport_delay_s})")
        if self.plant.model == "mujoco" and ideal:
            raise ValueError("plant.model: 'mujoco' simulates the wheels' dynamics; velocity_loop = 'none' has none: "
                             "set plant.model = \"reduced\"")
        if self.plant.model == "mujoco":
            # what the MuJoCo plant's motor model does not have (the reduced model's driver and dynamics)
            drive = [k for k, on in (("motors.current_limit_a", self.motors.current_limit_a is not None),
                                     ("supply.internal_resistance_ohm", self.supply.internal_resistance_ohm > 0),
                                     ("supply.regeneration = false", not self.supply.regeneration),
                                     ("robot.com_lateral_offset_m", self.robot.com_lateral_offset_m != 0),
                                     ("disturbances.payload lateral_offset_m",
                                      any(p.lateral_offset_m != 0 for p in self.disturbances.payload)),
                                     ("disturbances.control_delay_s", self.disturbances.control_delay_s > 0),
                                     ("disturbances.measurement_delay_s",
                                      self.disturbances.measurement_delay_s > 0),
                                     ('output.log = "plant"', self.output.log == "plant")) if on]
            if drive:
                raise ValueError(f"plant.model: 'mujoco' does not model {', '.join(drive)}: set plant.model = "
                                 "\"reduced\", or leave them out")
        if self.smc_needs_dc and self.actuator.kind != "dc":
            raise ValueError("controller.smc.input_level: 'voltage' needs actuator.kind = 'dc' (got 'torque')")
        return self

    @property
    def smc_needs_dc(self) -> bool:
        return self.controller.velocity_loop == "smc" and self.controller.smc.input_level == "voltage"
