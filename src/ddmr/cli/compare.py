"""``ddmr compare``: tracking-law + velocity-loop combinations on one scenario, ranked."""

from __future__ import annotations

import sys
import time

from .common import UserError, stage_progress


def cmd_compare(args) -> int:
    from rich.console import Console

    from ..analysis import compare
    from ..analysis.outputs import said
    from ..scenario import ScenarioError
    start = time.perf_counter()
    try:
        plan = compare.plan(args.file, args.controllers, overrides=args.set, sweep_path=args.sweep,
                            rank_by=args.rank_by)
        with stage_progress(True) as progress:
            outcome = compare.run_compare(plan, args.out, force=args.force, progress=progress)
    except ScenarioError as exc:
        raise UserError("\n".join(exc.problems)) from None
    except compare.CompareError as exc:
        raise UserError(str(exc)) from None
    table = compare.ranking_table(outcome)
    console = Console(highlight=False)
    if not console.is_terminal:                 # a file or a pipe: the table's own width, never wrapped
        console = Console(highlight=False, width=Console(width=1000).measure(table).maximum)
    console.print(table)
    print(f"{said(outcome.target)}/ (ranking.json, ranking.csv, report.html, figures/) in "
          f"{time.perf_counter() - start:.1f} s")
    for note in compare.notes(outcome):
        print(f"ddmr: warning: {note}", file=sys.stderr)
    # warnings and divergences are results: the exit status stays 0; each is said once, with its combinations
    for warning, controllers in compare.grouped_warnings(outcome):
        print(f"ddmr: warning: {args.file}: {', '.join(controllers)}: {warning}", file=sys.stderr)
    return 0

