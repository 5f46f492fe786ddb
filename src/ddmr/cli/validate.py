"""``ddmr init``, ``ddmr validate`` and ``ddmr schema``: write, check and describe scenario files."""

from __future__ import annotations

import sys

from .common import EXIT_USAGE, check_draws


def cmd_init(args) -> int:
    from ..analysis.outputs import output_file, said
    from ..scenario.template import init_template
    template = init_template()
    with output_file(args.path, force=args.force, option="init") as target:
        target.tmp.write_text(template)
    print(f"{said(target)} (the paper's nominal run, KBBC + PID); run it with: ddmr run {args.path}")
    return 0


def cmd_validate(args) -> int:
    from ..scenario import ScenarioError, load_scenario
    from ..scenario.checks import path_warnings, reference_warnings, setting_warnings
    failed = 0
    for name in args.files:
        try:
            sweep = _validate_sweep(name)
            if sweep is not None:
                print(f"{name}: ok (a sweep: {sweep})")
                continue
            scenario = load_scenario(name)
        except ScenarioError as exc:
            failed += 1
            for problem in exc.problems:
                print(f"ddmr: error: {problem}", file=sys.stderr)
        else:
            users = [v for v in (scenario.controller.tracking, scenario.controller.velocity_loop) if ":" in v]
            # a user's part is code: validate imported it and ran its law on one sample, and says so
            print(f"{name}: ok" + (f" (user code: {', '.join(users)}, imported; its law compiled and run on one "
                                   "sample)" if users else ""))
            if scenario.motors.preset is not None:      # what the preset gave, and what the scenario set over it
                from ..model.presets import motors_summary
                print(f"{name}: {motors_summary(scenario.motors)}")
            # unit slips, empty windows, what the reference asks beyond the motors: warnings, not
            # errors (exit status unchanged)
            for warning in setting_warnings(scenario) + path_warnings(scenario) + reference_warnings(scenario):
                print(f"ddmr: warning: {name}: {warning}", file=sys.stderr)
    return EXIT_USAGE if failed else 0


def _validate_sweep(name: str) -> str | None:
    """If ``name`` is a sweep file, check it all (draws included) and return its size;
    ``None`` for a file that is not a sweep (or cannot be read: the scenario check says why)."""
    from ..scenario import ScenarioError, read_toml
    from ..sweep.check import is_sweep_document, load_checked
    try:
        data = read_toml(name)
    except ScenarioError:
        return None
    if not is_sweep_document(data):
        return None
    from ..analysis.sweep_report import DEFAULT_CHUNK_SIZE
    checked = load_checked(name, chunk_size=DEFAULT_CHUNK_SIZE, data=data)
    check_draws(checked)
    return checked.estimate.summary()


def cmd_schema(args) -> int:
    from ..scenario.docs import json_schema, markdown
    sys.stdout.write(markdown() if args.markdown else json_schema() + "\n")
    return 0

