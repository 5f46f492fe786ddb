"""The kernel state of a plant, declared once (:data:`KERNEL_STATE`), and the functions on
N_STATE-tuples generated from it (:func:`state_function`).

Every engine's layout, the logged state signals, what a controller measures and the
divergence bounds come from the declaration; the indices (:data:`X` ... :data:`I_PEAK`) are
looked up by name.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from .._jit import njit
from .._vecmath import SINCOS_MAX_ABS


class StateVar(NamedTuple):
    """One entry of the kernel state: its label and unit, the bound beyond which a run has
    diverged (``math.inf``: none), whether the plant's physical state has it (logged as a
    signal), and whether a controller may measure it."""

    label: str
    unit: str
    bound: float = math.inf
    physical: bool = True
    measured: bool = True
    description: str = ""


#: The kernel state, declared once: every engine's layout, the logged state signals, what a
#: controller measures and the divergence bounds come from here. After the physical state and
#: the odometer, the run's totals, integrated with the motion (rates in :func:`plant_rates`):
#: energies [J] and the integrals of the squared torques and currents (for their RMS), then the
#: peaks of ``|τ|`` and ``|i|``, taken after every integrator step (:func:`track_peaks`; their
#: rates are 0), so that a run's peaks and RMS are the plant's, not only the control samples'.
KERNEL_STATE = (
    StateVar("x", "m", description="position of C, the axle midpoint"),
    StateVar("y", "m"),
    StateVar("theta", "rad", SINCOS_MAX_ABS, description="heading, integrated (not wrapped)"),
    StateVar("v", "m/s", 50.0, description="forward speed of C"),
    StateVar("omega", "rad/s", 500.0, description="yaw rate"),
    StateVar("i_R", "A", 1000.0, description="armature currents (DC motors only)"),
    StateVar("i_L", "A", 1000.0),
    StateVar("odo", "m", physical=False, description="odometer ∫ v dt: the wheel angles are (odo ± L θ)/R"),
    StateVar("electrical_energy", "J", physical=False, measured=False,
             description="∫ Σ u_j i_j dt at the motor terminals (net: energy fed back counts negative)"),
    StateVar("copper_loss", "J", physical=False, measured=False, description="∫ Σ R_a i_j² dt"),
    StateVar("gear_loss", "J", physical=False, measured=False,
             description="∫ Σ (N K_t i_j − τ_j) ω_j dt, the gearboxes' loss (>= 0)"),
    StateVar("friction_loss", "J", physical=False, measured=False, description="∫ Σ b ω_j² dt"),
    StateVar("supply_loss", "J", physical=False, measured=False,
             description="∫ R_s I_s² dt, in the supply's internal resistance"),
    StateVar("brake_energy", "J", physical=False, measured=False,
             description="energy fed back that a driver without regeneration dissipates"),
    StateVar("tau_R_sq", "N^2 m^2 s", physical=False, measured=False, description="∫ τ_R² dt"),
    StateVar("tau_L_sq", "N^2 m^2 s", physical=False, measured=False, description="∫ τ_L² dt"),
    StateVar("i_R_sq", "A^2 s", physical=False, measured=False, description="∫ i_R² dt"),
    StateVar("i_L_sq", "A^2 s", physical=False, measured=False, description="∫ i_L² dt"),
    StateVar("tau_R_peak", "N m", physical=False, measured=False, description="max |τ_R| so far"),
    StateVar("tau_L_peak", "N m", physical=False, measured=False, description="max |τ_L| so far"),
    StateVar("i_R_peak", "A", physical=False, measured=False, description="max |i_R| so far"),
    StateVar("i_L_peak", "A", physical=False, measured=False, description="max |i_L| so far"),
)
_NAMES = [v.label for v in KERNEL_STATE]
X, Y, THETA, V, OMEGA, I_R, I_L, ODO, ENERGY, COPPER = (_NAMES.index(n) for n in
    ("x", "y", "theta", "v", "omega", "i_R", "i_L", "odo", "electrical_energy", "copper_loss"))
GEAR, FRICTION, SUPPLY_LOSS, BRAKE, TAU_SQ, I_SQ, TAU_PEAK, I_PEAK = (_NAMES.index(n) for n in (
    "gear_loss", "friction_loss", "supply_loss", "brake_energy", "tau_R_sq", "i_R_sq", "tau_R_peak", "i_R_peak"))
N_STATE = len(KERNEL_STATE)
#: The run's totals (energies, squared integrals, peaks): entries ENERGY .. N_STATE − 1.
TOTAL_LABELS = tuple(_NAMES[ENERGY:])
STATE_LABELS = tuple(v.label for v in KERNEL_STATE if v.physical)
STATE_UNITS = tuple(v.unit for v in KERNEL_STATE if v.physical)
N_MEASURED = sum(v.measured for v in KERNEL_STATE)   # a controller sees the first N_MEASURED
STATE_BOUNDS = tuple(v.bound for v in KERNEL_STATE)


def state_function(name: str, args: str, body: str, **names):
    """A function of N_STATE-tuples written out entry by entry (straight-line code on scalars,
    which vectorises), generated so that it follows :data:`KERNEL_STATE`."""
    ns: dict = dict(names)
    exec(f"def {name}({args}):\n    return ({body},)\n", ns)
    return njit(inline="always", error_model="numpy")(ns[name])      # (not cached: no source file)
