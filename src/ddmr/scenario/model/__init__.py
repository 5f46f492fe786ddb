"""The scenario file: one validated description of a run (robot, motors, actuator,
trajectory, controller, disturbances, simulation, output).

Every section rejects unknown keys, so a misspelt gain is an error, never ignored.
Units are in the key names (``_m``, ``_s``, ``_kg`` ...) or in the description.

The schema, by section: :mod:`.sections` (the sections' base and types, the sections made
from a class's parameter declarations, and the robot's: robot, motors, supply, actuator,
plant), :mod:`.trajectory`, :mod:`.controller`, :mod:`.disturbances`, :mod:`.simulation`
(simulation, metrics, output) and :mod:`.scenario` (the whole file). Importing it imports
no simulation engine.
"""

from .controller import Controller
from .disturbances import (AngularLimits, AxisLimits, Disturbances, Encoder, Limits, LinearLimits, Mismatch, Noise,
                           PayloadEvent, WheelLimits)
from .scenario import Scenario
from .sections import Actuator, Flag, Motors, NonNeg, Num, PlantModel, Pos, Robot, Section, Supply, section_model
from .simulation import AUTO_SETTLING_S, FIGURES, Metrics, Output, Simulation, auto_duration_s
from .trajectory import (TRAJECTORY_KINDS, CircleTrajectory, FigureEightTrajectory, LineTrajectory,
                         SineThenLineTrajectory, Trajectory, WaypointsTrajectory)

__all__ = ["AUTO_SETTLING_S", "Actuator", "AngularLimits", "AxisLimits", "CircleTrajectory", "Controller",
           "Disturbances", "Encoder", "FIGURES", "FigureEightTrajectory", "Flag", "Limits", "LineTrajectory",
           "LinearLimits", "Metrics", "Mismatch", "Motors", "Noise", "NonNeg", "Num", "Output", "PayloadEvent",
           "PlantModel", "Pos", "Robot", "Scenario", "Section", "Simulation", "SineThenLineTrajectory", "Supply",
           "TRAJECTORY_KINDS", "Trajectory", "WaypointsTrajectory", "WheelLimits", "auto_duration_s",
           "section_model"]
