"""Warnings on a run: what the reference asks of the motors and what its settings and path
give (before it runs), and the verdict on a finished run's metrics.

**What the reference asks.** Along the reference, the torques the wheels must give follow
from the dynamics (flatness: ``v_r, ω_r, v̇_r, ω̇_r``), ``τ_R + τ_L = R (M_v v̇_r − m_c d ω_r²) +
b (ω_R + ω_L)`` and ``τ_R − τ_L = (R/L)(M_ω ω̇_r + m_c d ω_r v_r) + b (ω_R − ω_L)``, the wheel
speeds from ``ω_j = (v_r ± L ω_r)/R``, and the armature voltages (steady current, ``L_a``
neglected) from ``u_j = R_a τ_j / k_τ + k_e ω_j``. :func:`reference_warnings` compares them
with the no-load speed ``U_max / k_e``, the stall torque ``k_τ U_max / R_a`` (or the ideal
drives' torque limit) and the supply ``U_max``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ...model.plant import Plant
from ...sim.windows import MetricSettings
from .step import plant_phases


#: Fractions of samples above which a run is warned about: at the supply (or torque) limit,
#: in the command limiter.
SATURATED_WARNING_FRACTION = 0.2
LIMITED_WARNING_FRACTION = 0.2
#: Full swings of a wheel's input per second, as a fraction of the control rate, above which
#: the input is said to chatter (1: from limit to limit at every sample).
CHATTER_WARNING_FRACTION = 0.1
#: Most reference samples the feasibility check looks at (the control grid, or this many).
_REFERENCE_SAMPLES = 200_001


# ---------------------------------------------------------------- what the reference asks

class Demands(NamedTuple):
    """What the reference asks of each wheel (R, L) at times ``t_s`` (n,): ``speed_rad_s``,
    ``torque_nm`` and (DC motors) ``voltage_v``, each (2, n); ``ref`` (n, 7)."""

    t_s: np.ndarray
    ref: np.ndarray
    speed_rad_s: np.ndarray
    torque_nm: np.ndarray
    voltage_v: np.ndarray | None


def reference_demands(plant: Plant, trajectory, duration_s: float, payloads=(), *,
                      samples: int = 20_001) -> Demands:
    """:class:`Demands` of the reference over ``[0, duration_s]`` on the REAL ``plant``
    (each payload phase from its landing on); formulas in the module docstring."""
    t = np.linspace(0.0, duration_s, max(2, int(samples)))
    ref = trajectory.sample(t)
    v, w, vd, wd = ref[:, 3], ref[:, 4], ref[:, 5], ref[:, 6]
    torque = np.empty((2, t.size))
    speed = np.empty((2, t.size))
    landings = [0.0] + sorted(p.time_s for p in payloads if p.mass_kg > 0.0)
    phases = plant_phases(plant, payloads)
    for k, (start, p) in enumerate(zip(landings, phases)):
        mask = t >= start - 1e-12 if k else np.ones(t.size, dtype=bool)
        c = p.consts()
        w_r, w_l = (v + c.L * w) / c.R, (v - c.L * w) / c.R
        total = c.R * (c.M_v * vd - c.m_c_d * w * w) + c.b * (w_r + w_l)
        diff = (c.R / c.L) * (c.M_w * wd + c.m_c_d * w * v) + c.b * (w_r - w_l)
        torque[0, mask], torque[1, mask] = 0.5 * (total + diff)[mask], 0.5 * (total - diff)[mask]
        speed[0, mask], speed[1, mask] = w_r[mask], w_l[mask]
    voltage = None
    if plant.is_dc:
        c = plant.consts()
        voltage = c.R_a * torque / c.k_tau + c.k_emf * speed
    return Demands(t, ref, speed, torque, voltage)


_SLOWER = {"line": "lower trajectory.speed_m_s", "circle": "lower trajectory.speed_m_s",
           "waypoints": "lower trajectory.speed_m_s", "sine_then_line": "lower trajectory.x_speed_m_s",
           "figure_eight": "raise trajectory.period_s"}
_WHEEL = ("right", "left")


def reference_warnings(scenario, spec=None) -> list[str]:
    """Warnings, one line each, where the reference asks more wheel speed than the motors'
    no-load speed, more torque than their stall torque (or the ideal drives' limit), or a
    speed and torque together that need more than the supply (:func:`reference_demands`).
    ``spec``: the scenario's :class:`ddmr.scenario.RunSpec` (built if not given)."""
    if spec is None:
        from ..build import build
        spec = build(scenario)
    duration = float(spec.sim_kwargs["duration_s"])
    period = float(spec.sim_kwargs["control_period_s"])
    n = min(int(round(duration / period)) + 1, _REFERENCE_SAMPLES)
    try:
        with np.errstate(all="ignore"):
            d = reference_demands(spec.plant, spec.trajectory, duration, spec.disturbances.payloads, samples=n)
    except (ValueError, ArithmeticError):       # a reference that cannot be sampled: nothing to say
        return []
    slower = _SLOWER.get(scenario.trajectory.kind, "slow the trajectory")
    c = spec.plant.consts()
    out = []

    def where(j, k):
        return (f"the {_WHEEL[j]} wheel at t = {d.t_s[k]:.4g} s (v_r = {d.ref[k, 3]:.3g} m/s, "
                f"omega_r = {d.ref[k, 4]:.3g} rad/s)")
    j, k = np.unravel_index(np.argmax(np.abs(d.torque_nm)), d.torque_nm.shape)
    tau = float(abs(d.torque_nm[j, k]))
    if spec.plant.is_dc:
        stall = c.k_tau * min(c.u_max / c.R_a, c.i_max)        # the driver's current limit caps it
        no_load = c.u_max / c.k_emf
        js, ks = np.unravel_index(np.argmax(np.abs(d.speed_rad_s)), d.speed_rad_s.shape)
        fast = float(abs(d.speed_rad_s[js, ks]))
        if fast > no_load * (1 + 1e-9):
            out.append(f"the reference asks {fast:.4g} rad/s of {where(js, ks)}, more than the motors' "
                       f"no-load speed U_max/(K_b N) = {no_load:.4g} rad/s: the robot cannot keep up; "
                       f"{slower}, or raise motors.supply_voltage_v or lower motors.gear_ratio")
        if tau > stall * (1 + 1e-9):
            limited = c.i_max < c.u_max / c.R_a
            out.append(f"the reference needs {tau:.3g} N m of {where(j, k)}, more than the motors' stall "
                       + (f"torque at the driver's current limit, eta N K_t i_max = {stall:.3g} N m; {slower}, "
                          "or raise motors.current_limit_a or motors.gear_ratio" if limited else
                          f"torque eta N K_t U_max/R_a = {stall:.3g} N m; {slower}, or raise "
                          "motors.gear_ratio or motors.supply_voltage_v"))
        if not out:
            jv, kv = np.unravel_index(np.argmax(np.abs(d.voltage_v)), d.voltage_v.shape)
            volts = float(abs(d.voltage_v[jv, kv]))
            if volts > c.u_max * (1 + 1e-9):
                out.append(f"the reference needs {volts:.4g} V at {where(jv, kv)} (R_a tau/(eta N K_t) + "
                           f"K_b N omega with tau = {d.torque_nm[jv, kv]:.3g} N m, omega = "
                           f"{d.speed_rad_s[jv, kv]:.4g} rad/s), more than motors.supply_voltage_v = "
                           f"{c.u_max:g} V: that speed and torque together are beyond the motors; {slower}, "
                           "or raise motors.supply_voltage_v")
    elif tau > c.u_max * (1 + 1e-9):
        out.append(f"the reference needs {tau:.3g} N m of {where(j, k)}, more than actuator.torque_limit_nm "
                   f"= {c.u_max:g} N m; {slower}, or raise actuator.torque_limit_nm")
    return out


# ---------------------------------------------------------------- the verdict on a run

def _pct(fraction: float) -> str:
    return f"{100.0 * fraction:.4g} %"


def path_end_s(scenario) -> float | None:
    """When the scenario's reference stops at the end of its path [s] (``kind = "waypoints"``);
    None for a path that never ends."""
    end = getattr(scenario.trajectory, "end_time_s", None)
    try:
        return None if end is None else float(end())
    except ValueError:
        return None


def outcome_warnings(scenario, metrics: dict, *, diverged: bool = False) -> list[str]:
    """Warnings, one line each, on a finished run's ``metrics``: the path never captured, or
    captured only after the reference stopped at the path's end (:func:`path_end_s`), the supply (or torque) limit or the command limiter active on more than 20 % of the
    samples, inputs that chatter (more full swings per second than 10 % of the control
    rate). None for a diverged run (its status says what happened)."""
    if diverged:
        return []
    out = []
    settings = getattr(scenario, "metrics", None) or MetricSettings()
    radius, late = settings.capture_radius_m, settings.late_after_s
    gains, calmer = scenario.controller.loop_class.retune_hints()
    if "capture_time_s" in metrics and metrics["capture_time_s"] is None:
        worst = metrics.get("max_position_error_late_m")
        out.append(f"the robot never captured the path: its position error did not stay below "
                   f"metrics.capture_radius_m = {radius:g} m"
                   + (f" (largest after {late:g} s: {worst:.3g} m)" if worst is not None else "")
                   + f"; see the other warnings, retune the controller ({gains}) or raise "
                     "metrics.capture_radius_m")
    captured, end = metrics.get("capture_time_s"), path_end_s(scenario)
    if captured is not None and end is not None and captured >= end - 1e-9:
        out.append(f"the robot captured the path only after it ended: its position error stayed below "
                   f"metrics.capture_radius_m = {radius:g} m from t = {captured:.4g} s, after the reference "
                   f"stopped at its last waypoint at {end:.4g} s; it caught up with a parked reference, not a "
                   f"moving one (a sweep does not count it as captured); retune the controller ({gains}), "
                   "slow the trajectory or raise metrics.capture_radius_m")
    sat = metrics.get("supply_saturated_fraction")
    if sat is not None and sat > SATURATED_WARNING_FRACTION:
        if scenario.actuator.kind == "dc":
            limit = f"the supply limit (motors.supply_voltage_v = {scenario.motors.supply_voltage_v:g} V)"
            key = "motors.supply_voltage_v"
        else:
            limit = f"the torque limit (actuator.torque_limit_nm = {scenario.actuator.torque_limit_nm:g} N m)"
            key = "actuator.torque_limit_nm"
        out.append(f"a wheel's input is at {limit} on {_pct(sat)} of the samples (more than "
                   f"{_pct(SATURATED_WARNING_FRACTION)}): the actuators cannot do what the controller asks; "
                   f"{calmer}, or raise {key}")
    limited = metrics.get("command_limited_fraction")
    if limited is not None and limited > LIMITED_WARNING_FRACTION:
        out.append(f"the command limits (disturbances.limits) changed (v_c, omega_c) on {_pct(limited)} of "
                   f"the samples (more than {_pct(LIMITED_WARNING_FRACTION)}): the limits, not the tracking "
                   f"law, set the motion; raise the disturbances.limits values or "
                   f"{_SLOWER.get(scenario.trajectory.kind, 'slow the trajectory')}")
    variation = metrics.get("control_total_variation_v_per_s")
    u_max = scenario.motors.supply_voltage_v if scenario.actuator.kind == "dc" else scenario.actuator.torque_limit_nm
    swings = None if variation is None else variation / (2.0 * u_max)
    rate = 1.0 / scenario.simulation.control_period_s
    if swings is not None and swings > CHATTER_WARNING_FRACTION * rate:
        unit = "V" if scenario.actuator.kind == "dc" else "N m"
        out.append(f"the wheel inputs chatter: they swing across their whole range (±{u_max:g} {unit}) {swings:.3g} "
                   f"times per second (control_total_variation_v_per_s = {variation:.3g}), more than "
                   f"{_pct(CHATTER_WARNING_FRACTION)} of the {rate:g} Hz "
                   f"{'control' if scenario.simulation.mode == 'sampled' else 'logging'} rate; such an input wears the "
                   f"drives, and the energy it draws depends on the integrator step; {calmer}")
    return out


def setting_warnings(scenario, spec=None) -> list[str]:
    """Warnings, one line each, on the scenario's values themselves: the likely unit slips
    (:mod:`ddmr.scenario.plausible`) and a metric window that holds no sample (the late
    window starting after the run's last sample). ``spec``: its RunSpec, if built."""
    from ..plausible import unit_slip_warnings
    out = unit_slip_warnings(scenario)
    sim = scenario.simulation
    duration = float(spec.sim_kwargs["duration_s"]) if spec is not None else sim.duration_s
    if isinstance(duration, float):
        last = round(duration / sim.control_period_s) * sim.control_period_s       # the last sample [s]
        late = scenario.metrics.late_after_s
        if late > last + 1e-9:
            out.append(f"metrics.late_after_s = {late:g} s is after the run's last sample ({last:.10g} s, "
                       f"simulation.duration_s = {duration:g} s): the late window is empty and "
                       "max_position_error_late_m will have no value; lower metrics.late_after_s")
    return out


def path_warnings(scenario, spec=None) -> list[str]:
    """Warnings, one line each, on where the run starts and what its path reaches: the robot
    left at the default start (the origin: ``simulation.initial_pose`` not set) farther than
    ``metrics.capture_radius_m`` from the reference's position at t = 0 (any trajectory; a
    start the scenario sets is taken as meant, e.g. an initial error to recover from), and a
    waypoint path whose legs are too short to reach its cruise ``trajectory.speed_m_s`` (with
    the peak it reaches). ``spec``: its RunSpec, if built."""
    if spec is None:
        from ..build import build
        spec = build(scenario)
    out = []
    try:
        ref = spec.trajectory.sample(0.0)
    except (ValueError, ArithmeticError):          # a reference that cannot be sampled: nothing to say
        return out
    x0, y0 = (float(v) for v in spec.sim_kwargs["initial_state"][:2])
    xr, yr, thr = (round(float(v), 9) + 0.0 for v in ref[:3])      # 0, not 6.1e-17
    gap = math.hypot(x0 - float(ref[0]), y0 - float(ref[1]))
    radius = scenario.metrics.capture_radius_m
    if gap > radius and "initial_pose" not in scenario.simulation.model_fields_set:
        out.append(f"the robot starts {gap:.4g} m from the reference: at ({x0:g}, {y0:g}) (simulation.initial_pose "
                   "not set: the origin) "
                   f"while the reference starts at ({xr:g}, {yr:g}), heading {thr:g} rad, farther than "
                   f'metrics.capture_radius_m = {radius:g} m; set simulation.initial_pose = "path" to start on it')
    peak = getattr(spec.trajectory, "peak_speed_m_s", None)
    target = getattr(scenario.trajectory, "speed_m_s", None)
    if scenario.trajectory.kind == "waypoints" and peak is not None and peak < target * (1 - 1e-9):
        out.append(f"trajectory.speed_m_s = {target:g} m/s is never reached: the reference peaks at {peak:.4g} m/s "
                   f"(no leg is long enough to reach it at trajectory.max_acceleration_m_s2 = "
                   f"{scenario.trajectory.max_acceleration_m_s2:g} m/s^2 between the slower stretches either side: "
                   "the ends, stops and corner blends, v <= sqrt(max_lateral_acceleration_m_s2 r)); lower "
                   "trajectory.speed_m_s or raise the acceleration")
    return out


def run_warnings(scenario, metrics: dict, *, diverged: bool = False, spec=None) -> list[str]:
    """Everything a run is warned about: :func:`reference_warnings`, :func:`setting_warnings`
    and :func:`path_warnings` (before it runs) then :func:`outcome_warnings` (on its metrics)."""
    return (reference_warnings(scenario, spec) + setting_warnings(scenario, spec) + path_warnings(scenario, spec)
            + outcome_warnings(scenario, metrics, diverged=diverged))
