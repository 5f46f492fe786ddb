"""Every metric of a run, declared once: its key (as in ``metrics.json``), its unit, which way
is better, how it is computed, and its row in the report.

The engines fill the metrics in this order (:mod:`ddmr.sim.streaming`, one slot per key);
``METRIC_UNITS``, the report's table, ``ddmr compare``'s ranking and ``docs/metrics.md``
read these declarations. A light module (no numba, no engine).
"""

from __future__ import annotations

from typing import NamedTuple

from .windows import MAX_LANDINGS


class Metric(NamedTuple):
    """One metric of a run."""

    key: str                    # its name in metrics.json, runs.parquet, --rank-by
    unit: str                   # SI ("-": none)
    how: str                    # how it is computed from the run
    better: str | None = "min"  # "min": the smaller the better; None: neither (no best is marked)
    label: str = ""             # its row of the report's table ("": not one)


#: The tracking errors of the TRUE pose: (signal, unit, as the report writes it).
_ERRORS = (("e_x", "m", "e_x"), ("e_y", "m", "e_y"), ("e_theta", "rad", "e_θ"))
#: Per error: (suffix, unit of ``u``, the report's words, how).
_ERROR_KINDS = (
    ("iae", "{u} s", "IAE ∫|e|dt", "∫ |{e}| dt over the run (trapezoidal over the samples)"),
    ("ise", "{u}^2 s", "ISE ∫e²dt", "∫ {e}² dt over the run (trapezoidal over the samples)"),
    ("itae", "{u} s^2", "ITAE ∫t|e|dt", "∫ t |{e}| dt over the run (trapezoidal over the samples)"),
    ("rms", "{u}", "RMS", "√(mean of {e}² over the samples)"),
    ("max", "{u}", "max |e|", "largest |{e}| over the samples"),
)
_DC = " (DC motors only; none for ideal drives)"


def _wheels(quantity: str, unit: str, symbol: str, label: bool, dc: str = "") -> tuple[Metric, ...]:
    out = []
    for side in ("R", "L"):
        s = symbol.format(j=side)
        out += [Metric(f"{quantity}_{side}_peak_{unit.replace(' ', '').lower()}", unit,
                       f"largest |{s}| at any integrator step (between the samples too){dc}",
                       label=f"peak |{s}|" if label else ""),
                Metric(f"{quantity}_{side}_rms_{unit.replace(' ', '').lower()}", unit,
                       f"√(∫ {s}² dt / T), integrated with the plant over the run's span T{dc}",
                       label=f"RMS {s}" if label else "")]
    return tuple(out)


METRICS: tuple[Metric, ...] = (
    *(Metric(f"{e}_{k}", unit.format(u=u), how.format(e=e), label=f"{name} {words}")
      for e, u, name in _ERRORS for k, unit, words, how in _ERROR_KINDS),
    Metric("max_position_error_late_m", "m", "largest position error √(e_x² + e_y²) over the samples at "
           "t >= metrics.late_after_s (none: the run ends before, or diverged)",
           label="max position error in the late window (metrics.late_after_s)"),
    Metric("capture_time_s", "s", "the first sample from which the position error stays below "
           "metrics.capture_radius_m to the end (none: never, or the run diverged)",
           label="capture time (error < 5 cm for good; – = never)"),
    *_wheels("tau", "N m", "τ_{j}", True),
    Metric("electrical_energy_j", "J", "∫ (u_R i_R + u_L i_L) dt at the motor terminals, net of what the motors "
           "feed back" + _DC, label="electrical energy drawn (net)"),
    # time at the supply limit is neither good nor bad in itself (a bang-bang law lives there)
    Metric("supply_saturated_fraction", "-", "fraction of the samples where an applied input is at the actuator's "
           "limit (the supply voltage, the torque limit)", better=None, label="fraction of samples at the supply limit"),
    Metric("copper_loss_j", "J", "∫ R_a (i_R² + i_L²) dt, heat in the armatures" + _DC),
    Metric("command_limited_fraction", "-", "fraction of the samples where the command limits (disturbances.limits) "
           "cut the tracking law's command"),
    Metric("control_total_variation_v_per_s", "V/s or N m/s", "Σ (|Δu_R| + |Δu_L|) / 2 over the samples, per second "
           "of the run: how much the input chatters"),
    *_wheels("i", "A", "i_{j}", False, _DC),
    Metric("gear_loss_j", "J", "energy lost in the gearboxes (the efficiency by the direction of the power flow)" + _DC),
    Metric("friction_loss_j", "J", "energy lost to the drivetrains' viscous friction"),
    Metric("supply_loss_j", "J", "energy lost in the supply's internal resistance" + _DC),
    Metric("brake_energy_j", "J", "energy the driver burns instead of returning it to the supply "
           "(supply.regeneration = false)" + _DC),
    Metric("supply_energy_j", "J", "what the source gave: electrical_energy_j + supply_loss_j + brake_energy_j" + _DC),
    *(m for p in range(1, MAX_LANDINGS + 1) for m in (
        Metric(f"payload{p}_max_position_error_m", "m", f"largest position error from payload landing {p} to the "
               "next landing or the end (none: no such landing, or the run diverged)"),
        Metric(f"payload{p}_recovery_time_s", "s", f"time from payload landing {p} until the position error stays "
               "below metrics.capture_radius_m within its window (0: it never left; none: not by the window's "
               "end, no such landing, or the run diverged)"))),
)

METRIC_KEYS = tuple(m.key for m in METRICS)
#: The unit of every metric.
METRIC_UNITS = {m.key: m.unit for m in METRICS}
assert len(set(METRIC_KEYS)) == len(METRIC_KEYS)


def markdown() -> str:
    """``docs/metrics.md``: every metric, generated from :data:`METRICS`."""
    rows = [f"| `{m.key}` | {m.unit} | {'smaller' if m.better == 'min' else '–'} | {m.how.replace('|', chr(92) + '|')} |"
            for m in METRICS]
    return "\n".join([
        "# Metrics of a run", "",
        "Generated from `ddmr.sim.metric_defs.METRICS` (`python -m ddmr.sim.metric_defs > docs/metrics.md`); "
        "every engine (a single run, the batch, a sweep) gives each of them, in `metrics.json`, `runs.parquet` "
        "and `ddmr compare`'s ranking (`--rank-by KEY`). The errors are those of the true pose; a metric without "
        "a value is `null` in `metrics.json` and NaN in a sweep's runs.", "",
        "| key | unit | better | how |", "|---|---|---|---|", *rows, ""])


if __name__ == "__main__":
    print(markdown(), end="")
