"""``ddmr sweep``: a sweep of scenarios, new (``--out``) or resumed (``--resume``)."""

from __future__ import annotations

import sys
import time

from .common import UserError, check_draws


def cmd_sweep(args) -> int:
    from ..analysis import sweep_report
    from ..analysis.outputs import free_bytes, said
    from ..scenario import ScenarioError
    from ..sweep.check import load_checked
    if args.chunk_size is not None and args.chunk_size < 1:
        raise UserError(f"--chunk-size must be >= 1, got {args.chunk_size}")
    if args.scheduler is not None and args.engine != "dask":
        raise UserError(f"--scheduler: only with --engine dask (the local engine runs on this machine's "
                        f"cores) (got {args.scheduler!r})")
    scheduler = None
    if args.engine == "dask":
        if not args.scheduler:
            raise UserError("--engine dask needs --scheduler ADDRESS (e.g. tcp://10.0.0.5:8786)")
        try:
            import dask.distributed  # noqa: F401
        except ImportError:
            raise UserError("--engine dask needs Dask: pip install 'ddmr[dask]'") from None
        from ..sweep.scheduler import SchedulerError, check_scheduler
        try:        # connected (with a timeout) and known to be a scheduler before anything is made
            scheduler = check_scheduler(args.scheduler)
        except SchedulerError as exc:
            raise UserError(str(exc)) from None
    if args.resume and args.out:
        raise UserError("give SWEEP.toml --out DIR (a new sweep) or --resume DIR (an interrupted one), not both")
    if not args.resume and (args.file is None or args.out is None):
        raise UserError("give SWEEP.toml and --out DIR, or --resume DIR")
    if args.resume and args.force:
        raise UserError("--force replaces a directory with a new sweep (--out); --resume keeps what is done")
    target = None
    try:
        if args.resume:
            state = sweep_report.open_sweep(args.resume, chunk_size=args.chunk_size, sweep_file=args.file)
            for note in state.notes:
                print(f"ddmr: warning: {note}", file=sys.stderr)
        else:
            chunk_size = args.chunk_size or sweep_report.DEFAULT_CHUNK_SIZE
            sweep_report.check_new_out(args.out, force=args.force)
            checked = load_checked(args.file, chunk_size=chunk_size, free_bytes=free_bytes(args.out))
            state, target = sweep_report.prepare(args.out, checked.sweep, checked.resolved, chunk_size=chunk_size,
                                                 force=args.force, check=lambda: check_draws(checked),
                                                 columns=checked.columns)
    except ScenarioError as exc:
        raise UserError("\n".join(exc.problems)) from None
    except sweep_report.SweepError as exc:
        raise UserError(str(exc)) from None
    try:
        total, left = state.counts()
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn
        start = time.perf_counter()
        with Progress("[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(),
                      "[cyan]{task.fields[rate]} runs/s", TimeRemainingColumn()) as bar:
            task = bar.add_task("sweep", total=total, completed=total - left, rate="-")
            done = [0]

            def tick(n):
                done[0] += n
                bar.update(task, advance=n, rate=f"{done[0] / (time.perf_counter() - start):.0f}")
            try:
                computed = sweep_report.compute(state, progress=tick, scheduler=scheduler)
            except ScenarioError as exc:   # cannot happen for a checked sweep; one line each if it does
                raise UserError("\n".join(exc.problems)) from None
            except sweep_report.SweepError as exc:     # the Dask cluster lost or failing midway
                raise UserError(str(exc)) from None
        try:
            summary = sweep_report.assemble(state)
        except sweep_report.SweepError as exc:
            raise UserError(str(exc)) from None
    finally:
        state.close()
    print(sweep_report.summary_table(summary))
    wrote = said(target) if target is not None else f"wrote {state.shown}"
    print(f"\n{computed} runs simulated in {time.perf_counter() - start:.1f} s; {wrote}/")
    return 0

