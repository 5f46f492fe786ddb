"""What a run runs with, as its record states it: the actuator's parameters and which the
scenario set (:func:`actuator_provenance`), and the integrator steps it takes
(:func:`resolved_substeps`)."""

from __future__ import annotations

from ...model.params import MOTOR_SYMBOLS, motor_note


def resolved_substeps(scenario) -> int:
    """``simulation.substeps`` of a validated scenario as the run will use it (``"auto"``
    resolved by :func:`ddmr.scenario.build`)."""
    if scenario.simulation.substeps != "auto":
        return scenario.simulation.substeps
    from ..build import build
    return build(scenario).sim_kwargs["substeps"]


def actuator_provenance(scenario) -> dict:
    """The actuator's parameters a scenario runs with and which of them it set.

    ``{"kind", "values", "assumed", "mismatch"}``: ``values`` every parameter of the
    actuator model (the nominal ones, the model the controller believes), ``assumed`` those
    the scenario did not set (ddmr's defaults stand in: pydantic's ``model_fields_set``),
    ``mismatch`` the factors of the real plant that differ from 1. With ``motors.preset``,
    also ``"preset"`` (its name) and ``"from_preset"`` (the fields it gave, neither set nor
    assumed).
    """
    if scenario.actuator.kind == "dc":
        motors = scenario.motors
        values = motors.params()
        mis = scenario.disturbances.mismatch.model_dump()
        preset = motors.from_preset()
        out = dict(kind="dc", values=values,
                   assumed=[f for f, _, _ in MOTOR_SYMBOLS if f not in motors.model_fields_set and f not in preset],
                   mismatch={f: mis[f] for f, _, _ in MOTOR_SYMBOLS if mis.get(f, 1.0) != 1.0})
        if motors.preset is not None:
            out.update(preset=motors.preset, from_preset=preset)
        return out
    act = scenario.actuator
    if act.kind == "velocity":
        return dict(kind="velocity", values={}, assumed=[], mismatch={})
    if act.kind == "velocity_lag":
        keys = ("tau_s", "max_wheel_accel_rad_s2", "transport_delay_s")
        return dict(kind="velocity_lag", values={k: getattr(act, k) for k in keys},
                    assumed=[k for k in keys if k not in act.model_fields_set], mismatch={})
    return dict(kind="torque", values=dict(torque_limit_nm=act.torque_limit_nm),
                assumed=[] if "torque_limit_nm" in act.model_fields_set else ["torque_limit_nm"], mismatch={})


def provenance_note(provenance: dict, *, short: bool = False) -> str:
    """:func:`ddmr.model.params.motor_note` of :func:`actuator_provenance` (or the ideal drives')."""
    if provenance["kind"] == "dc" and provenance.get("preset"):
        from ...model.presets import preset_note
        return preset_note(provenance, short=short)
    if provenance["kind"] == "dc":
        return motor_note(provenance["values"], provenance["assumed"], factors=provenance["mismatch"],
                          short=short)
    if provenance["kind"] == "velocity":
        return ("Ideal velocity-controlled wheels (velocity_loop = 'none'): the kinematic unicycle, no body "
                "dynamics, no motors.")
    if provenance["kind"] == "velocity_lag":
        v = provenance["values"]
        accel = "no acceleration limit" if v["max_wheel_accel_rad_s2"] is None else \
            f"at most {v['max_wheel_accel_rad_s2']:g} rad/s^2"
        return (f"Velocity-controlled wheels (velocity_loop = 'none') with a first-order lag of {v['tau_s']:g} s, "
                f"{accel}, {v['transport_delay_s']:g} s of transport delay; no motors.")
    limit = provenance["values"]["torque_limit_nm"]
    how = "ASSUMED (not set: ddmr's default, about the default motor's stall torque)" \
        if provenance["assumed"] else "as set in the scenario"
    return f"Ideal torque drives, limit {limit:g} N m, {how}."
