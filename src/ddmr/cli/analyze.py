"""``ddmr analyze``: the sampled loop's stability (poles, margins, largest stable period)."""

from __future__ import annotations

import contextlib
import json
import sys

from .common import EXIT_DIVERGED, UserError


def cmd_analyze(args) -> int:
    from ..analysis import stability
    from ..scenario import ScenarioError, build, load_scenario
    try:
        spec = build(load_scenario(args.file, args.set))
    except ScenarioError as exc:
        raise UserError("\n".join(exc.problems)) from None
    target = None
    with contextlib.ExitStack() as stack:
        if args.figures is not None:                  # claimed (and checked) before the analysis
            from ..analysis.outputs import output_directory
            target = stack.enter_context(output_directory(args.figures, kind="analyze", force=args.force,
                                                          option="--figures"))
        try:
            result = stability.analyze(spec, speed_m_s=args.speed, search_period=not args.no_period_search)
        except stability.AnalysisError as exc:
            raise UserError(f"{args.file}: {exc}") from None
        if target is not None:
            stability.bode_figure(spec, result, target.tmp / "bode.png")
            stability.poles_figure(result, target.tmp / "poles.png")
    if args.json:
        print(json.dumps(result, indent=2, default=str))
    else:
        for line in stability.summary_lines(result):
            print(line)
    if target is not None:
        from ..analysis.outputs import said
        print(f"{said(target)}/ (bode.png, poles.png)", file=sys.stderr if args.json else sys.stdout)
    if args.check and result["verdict"] != "stable":        # for scripts: exit 1 unless stable
        worst = max(result["phases"], key=lambda e: e["spectral_radius"])
        print(f"ddmr: error: {args.file}: the sampled loop is {result['verdict']}: spectral radius "
              f"{result['spectral_radius']:.6g} (stable: < 1) with {worst['mass_kg']:g} kg on board, at a "
              f"{1e3 * result['control_period_s']:g} ms control period", file=sys.stderr)
        return EXIT_DIVERGED
    return 0

