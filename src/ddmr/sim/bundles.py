"""What the compiled loops take, by name: a run's timing, its payload phases, what its
controller senses, the state one segment leaves to the next, and a batch's per-run inputs
and outputs.

NamedTuples: numba passes each as one typed tuple whose fields the kernels read by name, so
that a kernel takes a few of them instead of twenty-odd positional arrays. Build them with
the types noted (a Python ``int`` where it says int): a field of another type would compile
the kernels a second time.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Clock(NamedTuple):
    """A run's timing."""

    n_steps: int            # control periods (the run logs n_steps + 1 samples)
    substeps: int           # integrator steps per control period
    period: float           # control period [s]
    continuous: bool        # the controller evaluated at every integrator stage (else sampled, held)
    ref_step: int           # rows of the reference grid per control period


class Phases(NamedTuple):
    """A run's payload phases."""

    consts: np.ndarray      # (P, N_PC) the plant's constants from each phase on (PlantConsts, flattened)
    steps: np.ndarray       # (P,) int64: the control step at which each phase starts
    jumps: np.ndarray       # (P, 4) row-major J: (v, ω) becomes J (v, ω) as each phase starts


class Sensing(NamedTuple):
    """What stands between the plant and the controller."""

    noise: np.ndarray       # (n_steps + 1, N_NOISE) the measurement noise of each sample
    cpr: int                # encoder counts per wheel turn (0: exact wheel angles)
    delay: int              # whole control periods of actuation delay
    timing: np.ndarray      # (3,) [actuation delay's fraction, whole measurement periods, their fraction]


class Carry(NamedTuple):
    """What one segment of a run leaves to the next (updated in place)."""

    z: np.ndarray           # (N_STATE + N_CTRL_STATE,) the plant's and the controller's state
    counts: np.ndarray      # (2,) the encoders' last counts
    queue: np.ndarray       # (delay + 2, 2) the ring of delayed commands
    mbuf: np.ndarray        # (whole measurement periods + 2, N_MEASURED) the ring of delayed measurements


class BatchRuns(NamedTuple):
    """The per-run inputs of a batch of N runs (row i: run i)."""

    z0: np.ndarray          # (N, N_STATE + N_CTRL_STATE) initial states
    phases: np.ndarray      # (N, P, N_PC) as Phases.consts
    phase_steps: np.ndarray  # (N, P) int64, as Phases.steps (padding: never reached)
    jumps: np.ndarray       # (N, P, 4) as Phases.jumps
    pn: np.ndarray          # (N, N_PC) the controller's nominal plant, flattened
    cc: np.ndarray          # (N, width) the controller's constants, flattened
    noise_std: np.ndarray   # (N, N_NOISE) measurement noise standard deviations
    noise_seed: np.ndarray  # (N,) int64
    u_max: np.ndarray       # (N,) the input limit, for the saturation metric
    windows: np.ndarray     # (N, 2) [late_after_s, capture_radius_m]


class BatchOut(NamedTuple):
    """What a batch writes (row i: run i)."""

    metrics: np.ndarray     # (N, len(METRIC_KEYS))
    ok: np.ndarray          # (N,) bool: the run did not diverge
    trace_every: int        # samples between the points of a trace
    traces: np.ndarray      # (N, T) the position error every trace_every samples (T may be 0)
