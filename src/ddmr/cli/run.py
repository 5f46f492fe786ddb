"""``ddmr run``: one scenario into a results directory."""

from __future__ import annotations

import re
import sys
from pathlib import Path

from .common import EXIT_DIVERGED, UserError, parse_formats, stage_progress


def cmd_run(args) -> int:
    from ..analysis.outputs import said
    from ..analysis.run import check_run_fits, run_scenario, summary_table
    from ..scenario import ScenarioError, load_scenario
    try:
        scenario = load_scenario(args.file, args.set)
    except ScenarioError as exc:
        raise UserError("\n".join(exc.problems)) from None
    formats = parse_formats(args.format)
    out = Path(args.out) if args.out is not None else _default_run_dir(scenario.name, Path(args.file), args.force)
    try:
        estimate = check_run_fits(scenario, out)
    except ValueError as exc:
        raise UserError(f"{args.file}: {exc}") from None
    # on a terminal, the bar from the start: a first run compiles the kernels (about 40 s)
    # before the first sample, and a long one reports every 100,000 samples
    with stage_progress(True, first=("simulating (samples)", estimate.samples)) as progress:
        _, metrics, meta, target = run_scenario(scenario, out, formats=formats, force=args.force,
                                                progress=progress)
    print(summary_table(metrics, meta))
    print(f"\n{said(target)}/")
    for warning in meta.get("warnings", []):       # a warning is no error: the exit status stays
        print(f"ddmr: warning: {args.file}: {warning}", file=sys.stderr)
    if meta["status"] != "ok":
        print(f"ddmr: error: {args.file}: {meta['reason']}", file=sys.stderr)
        return EXIT_DIVERGED
    return 0


def _default_run_dir(name: str, scenario_file: Path, force: bool) -> Path:
    """``ddmr-runs/NAME``; if that exists (and ``force`` is off), ``ddmr-runs/NAME-2``, ``-3`` ...
    so that a run without ``--out`` never replaces an earlier one."""
    slug = re.sub(r"[^A-Za-z0-9_.-]+", "-", name).strip("-.") or scenario_file.stem
    slug = slug.lstrip(".") or "run"
    out = Path("ddmr-runs") / slug
    n = 2
    while not force and (out.exists() or out.with_name(f".{out.name}.partial").exists()):
        out, n = Path("ddmr-runs") / f"{slug}-{n}", n + 1
    return out

