"""Checks of a run against its physics: the integrator's step against the plant
(:mod:`.step`), what the reference asks of the motors and the verdict on a finished run
(:mod:`.verdicts`), and what the run's record states it ran with (:mod:`.provenance`)."""

from .provenance import actuator_provenance, provenance_note, resolved_substeps
from .step import (MAX_SUBSTEPS, OMEGA_MAX_RAD_S, REFUSE_TOLERANCE, STEP_TOLERANCE, V_MAX_M_S, Mode,
                   auto_substeps_problem, controller_modes, largest_step_s, plant_jacobian, plant_modes, plant_phases,
                   replay_step_s, stability_function, step_error, step_modes, substeps_needed, substeps_problem)
from .verdicts import (CHATTER_WARNING_FRACTION, LIMITED_WARNING_FRACTION, SATURATED_WARNING_FRACTION, Demands,
                       outcome_warnings, path_end_s, path_warnings, reference_demands, reference_warnings,
                       run_warnings, setting_warnings)

__all__ = ["Demands", "Mode", "REFUSE_TOLERANCE", "STEP_TOLERANCE", "actuator_provenance",
           "auto_substeps_problem", "controller_modes", "largest_step_s", "outcome_warnings", "plant_jacobian",
           "path_end_s", "plant_modes", "plant_phases", "provenance_note", "reference_demands", "reference_warnings",
           "replay_step_s", "resolved_substeps", "run_warnings", "setting_warnings", "stability_function", "step_error",
           "step_modes",
           "substeps_needed", "substeps_problem"]
