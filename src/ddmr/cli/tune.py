"""``ddmr tune``: a velocity loop's gains chosen by optimisation over a robustness set."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from .common import UserError


def cmd_tune(args) -> int:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from ..analysis import tune
    from ..analysis.outputs import hold, output_directory, remove_owned, said
    from ..scenario import ScenarioError
    fd, target, shown = None, None, args.resume or args.out
    try:
        if args.trials is not None and args.trials < 1:
            raise tune.TuneError(f"--trials: must be >= 1, got {args.trials}")
        if args.resume:
            if args.file or args.out or args.loop or args.robust or args.force:
                raise tune.TuneError("--resume DIR continues a study as it began: give no SCENARIO, --out, "
                                     "--loop, --robust or --force with it")
            directory = Path(args.resume)
            settings = tune.load_settings(directory, shown)
            fd = hold(directory, "--resume", shown)
            settings = tune.load_settings(directory, shown)      # again, now that no other command writes it
            robust = tune.robustness_set(settings)
            tune.check_dependencies(settings, robust, shown)
            trials = max(args.trials or settings["trials"], settings["trials"])
            if trials != settings["trials"]:
                from ..analysis.outputs import atomic_file
                settings["trials"] = trials
                atomic_file(directory / tune.SETTINGS, lambda p: p.write_text(json.dumps(settings, indent=2) + "\n"),
                            root=directory)
        else:
            missing = [o for o, v in (("SCENARIO", args.file), ("--loop", args.loop), ("--robust", args.robust),
                                      ("--out", args.out)) if not v]
            if missing:
                raise tune.TuneError(f"needs {', '.join(missing)} (or --resume DIR)")
            trials = 100 if args.trials is None else args.trials
            with output_directory(args.out, kind="tune", force=args.force) as target:
                settings = tune.new_settings(
                    args.file, args.set, args.loop, args.robust, objectives=args.objectives.split(","),
                    sampler=args.sampler, seed=args.seed, ranges=tune.parse_ranges(args.range),
                    params=[p.strip() for p in args.params.split(",")] if args.params else None,
                    penalty_saturation_m=args.penalty_saturation, penalty_chatter_m=args.penalty_chatter,
                    held_out_runs=args.held_out)
                settings["trials"] = trials
                robust = tune.robustness_set(settings)               # every draw checked before DIR is made
                settings.update(tune.dependencies(settings, robust))
                fd = hold(target.tmp)
                (target.tmp / tune.SETTINGS).write_text(json.dumps(settings, indent=2) + "\n")
            directory = target.path
        with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                      transient=True, disable=not sys.stderr.isatty()) as bar:
            task = bar.add_task("tuning", total=trials)

            def tick(done, total, best):
                bar.update(task, completed=done, description=f"tuning (best J {best:.4g} m)")
            try:
                doc = tune.run_study(settings, directory, trials=trials, progress=tick, robust=robust)
            except KeyboardInterrupt:
                print(f"ddmr: the study so far is kept: continue it with ddmr tune --resume {shown}", file=sys.stderr)
                raise
            except BaseException:
                if target is not None:          # a new study that failed: nothing of it is kept
                    remove_owned(directory)
                raise
    except ScenarioError as exc:
        raise UserError("\n".join(exc.problems)) from None
    except tune.TuneError as exc:
        raise UserError(str(exc)) from None
    finally:
        if fd is not None:
            os.close(fd)
    h = doc["held_out"]
    print(f"controller.{doc['loop']}: " + ", ".join(f"{k} {doc['start'][k]:.4g} -> {v:.4g}" for k, v in doc["best"].items()))
    for line in doc.get("not_tuned", []):
        print(line)
    invalid = doc.get("trials_invalid", 0)
    print(f"objective {doc['best_values'][0]:.4g} m (trial {doc['best_trial']}; {doc['trials_complete']} complete, "
          f"{doc['trials_pruned']} pruned{f' ({invalid} with a filter shorter than the control period)' if invalid else ''}"
          f", {doc['time_per_trial_s']:.3g} s a trial)")
    print(f"held out ({h['runs']} fresh draws): p95 max error after the window start {h['start']['p95_error_m']:.4g} m "
          f"-> {h['tuned']['p95_error_m']:.4g} m; saturated {h['start']['mean_saturated']:.3g} -> "
          f"{h['tuned']['mean_saturated']:.3g}")
    wrote = said(target) if target is not None else f"wrote {shown}"
    print(f"{wrote}/ (tuned.toml, tuning.json, report.html, study.db)")
    return 0

