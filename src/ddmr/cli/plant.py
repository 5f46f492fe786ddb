"""``ddmr plant``: replay wheel inputs from a CSV through the robot model."""

from __future__ import annotations

import sys
from pathlib import Path

from .common import EXIT_DIVERGED, UserError


def _parse_payload(text: str):
    from .._numbers import plain_number
    from ..model.params import Payload
    mass, sep, when = text.partition("@")
    if not sep:
        raise UserError(f"--payload must look like KG@SECONDS (e.g. 1.0@5), got {text!r}")
    values = []
    for name, part, unit in (("mass", mass, "kg"), ("time", when, "s")):
        value = plain_number(part)
        if value is None or value < 0:
            raise UserError(f"--payload {name} must be a finite number >= 0 {unit} (plain decimal, as in 1.0@5), "
                            f"got {part!r}")
        values.append(value)
    return Payload(mass_kg=values[0], time_s=values[1])


def read_inputs_csv(path: Path, actuator: str):
    """Read ``t,u_R,u_L`` (or ``t,tau_R,tau_L``) rows (:func:`ddmr.analysis.plant_io.read_inputs_csv`);
    ``UserError`` names the file, line and column."""
    from ..analysis.plant_io import InputError
    from ..analysis.plant_io import read_inputs_csv as read
    try:
        return read(path, actuator)
    except InputError as exc:
        raise UserError(str(exc)) from None


def _plant_of_scenario(path: str, actuator: str | None):
    """The REAL plant of a scenario file (robot, motors, actuator, with its
    ``disturbances.mismatch``: what ``ddmr run`` integrates) and its actuator kind;
    ``--actuator`` must agree with the scenario's."""
    from ..scenario import ScenarioError, build, load_scenario
    try:
        scenario = load_scenario(path)
    except ScenarioError as exc:
        raise UserError("\n".join(exc.problems)) from None
    kind = scenario.actuator.kind
    if actuator is not None and actuator != kind:
        raise UserError(f"--actuator {actuator} contradicts actuator.kind = {kind!r} in {path}; "
                        f"leave --actuator out (the scenario's is used) or make them agree")
    spec = build(scenario)
    return spec.plant, kind, spec.backend


def cmd_plant(args) -> int:
    from ..analysis import plant_io
    from ..analysis.outputs import check_output_file, output_file, said
    from ..model.plant import DCMotors, IdealTorque, Plant
    from ..scenario.checks import replay_step_s
    from ..sim.engine import replay
    inputs = [args.inputs] + ([args.scenario] if args.scenario else [])
    check_output_file(args.out, force=args.force, inputs=inputs)
    payload = _parse_payload(args.payload) if args.payload else None
    backend = None
    if args.scenario:
        plant, args.actuator, backend = _plant_of_scenario(args.scenario, args.actuator)
    else:
        args.actuator = args.actuator or "dc"
        plant = Plant(actuator=DCMotors() if args.actuator == "dc" else IdealTorque())
    if args.model == "mujoco" and backend is None:
        backend = _mujoco_settings()
    elif args.model == "reduced":
        backend = None
    t, u = read_inputs_csv(Path(args.inputs), args.actuator)
    try:
        if backend is not None:
            from ..sim.stepped import replay_stepped
            stepper = backend.make(plant)
            states = replay_stepped(stepper, plant, t, u, payload=payload)
            print(f"MuJoCo plant: the wheels slipped {stepper.slip_m():.4g} m in all (the reduced model's "
                  "no-slip assumption is off by that much)")
        else:
            # the default 0.25 ms step, or shorter where the plant's motors need it (ddmr.scenario.checks)
            states = replay(plant, t, u, payload=payload,
                            max_step_s=replay_step_s(plant, [payload] if payload is not None else []))
    except FloatingPointError as exc:
        print(f"ddmr: error: {args.inputs}: {exc}", file=sys.stderr)
        return EXIT_DIVERGED
    except ValueError as exc:                    # too many integrator steps
        raise UserError(f"{args.inputs}: {exc}") from None
    count, largest, first = plant_io.clipped(u, plant.input_limit)
    with output_file(args.out, force=args.force, inputs=inputs) as target:
        plant_io.write_states_csv(target.tmp, t, plant.state_labels, states)
    if count:
        unit = plant_io.UNITS[args.actuator]
        what = "supply" if args.actuator == "dc" else "torque limit"
        print(f"ddmr: warning: {args.inputs}: {count} of {len(t)} rows ask for more than the ±{plant.input_limit:g} "
              f"{unit} {what} (the first at t = {t[first]:g} s, the largest |input| {largest:.3g} {unit}); "
              f"the model clips them to ±{plant.input_limit:g} {unit}", file=sys.stderr)
    print(f"{said(target)} ({len(t)} rows)")
    return 0


def _mujoco_settings():
    try:
        import mujoco  # noqa: F401
    except ImportError:
        raise UserError("--model mujoco needs MuJoCo: pip install 'ddmr[mujoco]'") from None
    from ..model.mujoco_plant import MujocoSettings
    return MujocoSettings()

