"""The signals of a run, declared: their names and units, and the engine's limits that a
scenario is checked against. A light module (no numba, no engine), for the schema, the
readers of results and the reports."""

MODES = ("sampled", "continuous")
#: The defaults of a run, :func:`ddmr.sim.simulate`'s and the scenario's ``[simulation]``: the
#: paper's 20 s at 1 kHz [s].
DURATION_S = 20.0
CONTROL_PERIOD_S = 1e-3
MAX_SAMPLES = 10_000_000    # logged samples in one run: 25 signals x 8 bytes each, 2 GB

#: The plant-rate log (``output.log = "plant"``): one row per integrator step, what the wheels
#: figure shows (``u_R, u_L``: the armature voltages the driver applies; ``power`` at the terminals).
FINE_LABELS = ("t", "v", "omega", "i_R", "i_L", "tau_R", "tau_L", "u_R", "u_L", "power")
FINE_UNITS = {"t": "s", "v": "m/s", "omega": "rad/s", "i_R": "A", "i_L": "A", "tau_R": "N m", "tau_L": "N m",
              "u_R": "V or N m", "u_L": "V or N m", "power": "W"}
#: The totals that are signals of a run (cumulative energies [J]); the others feed the metrics only.
ENERGY_SIGNALS = ("electrical_energy", "copper_loss", "gear_loss", "friction_loss", "supply_loss", "brake_energy")
#: The unit of every signal of a run's log and of its derived signals.
SIGNAL_UNITS = {
    "t": "s", "x_r": "m", "y_r": "m", "theta_r": "rad", "v_r": "m/s", "omega_r": "rad/s",
    "x": "m", "y": "m", "theta": "rad", "v": "m/s", "omega": "rad/s", "i_R": "A", "i_L": "A",
    "e_x": "m", "e_y": "m", "e_theta": "rad",
    "e_x_measured": "m", "e_y_measured": "m", "e_theta_measured": "rad", "v_c": "m/s", "omega_c": "rad/s",
    "sigma_1": "-", "sigma_2": "-", "lyapunov": "m^2", "command_limited": "-",
    "u_R": "V, N m or rad/s", "u_L": "V, N m or rad/s", "tau_R": "N m", "tau_L": "N m",
    "electrical_energy": "J", "copper_loss": "J", "gear_loss": "J", "friction_loss": "J", "supply_loss": "J",
    "brake_energy": "J",
    "ex_world": "m", "ey_world": "m", "position_error": "m", "power": "W", "mass": "kg",
}
