"""Is this sampled loop stable, and up to which period? (``ddmr analyze``)

The closed loop is linearised about a steady straight motion at speed ``v`` (the reference
of the scenario's controller, turned into a line along x; every tracking law's errors are
then time-invariant), as the simulator runs it: the **one-sample map of the single-run
engine itself** (the compiled measurement, cascade, zero-order hold, RK4 substeps of the
plant, the delay queue; ``ddmr.sim.loop.run_segment``), differentiated by central
differences at its equilibrium (found by Newton's method on the same map). Its
eigenvalues are the closed-loop poles of the sampled system: stable when the spectral
radius ``ρ`` is below 1. Each pole is assigned to a channel by the left-right symmetry of
the straight motion: a pole of the **v channel** moves the robot symmetrically (``x, v,
i_R + i_L``), one of the **ω channel** antisymmetrically (``y, θ, ω, i_R − i_L``).

For the margins the loop is broken at the plant's input, one channel at a time (``u_Σ =
(u_R + u_L)/2`` for v, ``u_Δ = (u_R − u_L)/2`` for ω; the other closed), from the
linearised plant (one control period of the compiled plant step, the input held) and the
linearised controller (``controller_eval``, its states advanced by forward Euler); the two
pieces put back together are held equal to the engine's map (``assembled_error``). The
loop transfer ``L(z)`` goes to python-control (``control.ss``, ``control.margin``): gain
margin, phase margin and their crossover frequencies.

What it leaves out: measurement noise and encoder quantisation (not linear; the analysis
is of the noise-free loop), saturation (the equilibrium must be inside the limits; it says
so when it is not), and payloads are analysed as phases (the plant before and after each).
"""

from __future__ import annotations

from .linear import AnalysisError, MARGINAL, Pieces, LoopModel, EngineMap, jacobian, pole_labels, linearise, spectral_radius, channel_radius, inner_channel  # noqa: F401
from .margins import pieces, loop_transfer, frequency_response, margins, gain_range  # noqa: F401
from .verdict import verdict, check_analysable, largest_stable_period, default_speed, analyze, bode_figure, poles_figure, summary_lines  # noqa: F401
