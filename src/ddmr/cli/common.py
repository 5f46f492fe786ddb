"""What the commands share: the exit statuses, :class:`UserError` (a problem with the
user's input, printed by :func:`ddmr.cli.main` as ``ddmr: error:`` lines), the progress
bar of a staged command, the check of a sweep's draws and the ``--format`` option's value."""

from __future__ import annotations

import contextlib
import sys

EXIT_USAGE = 2
EXIT_DIVERGED = 1


class UserError(Exception):
    """A problem with the user's input; each line of its message is printed as one error line."""


@contextlib.contextmanager
def stage_progress(show: bool, first: tuple[str, int] | None = None):
    """A rich progress bar on stderr (when it is a terminal) for ``progress(stage, done, total)``;
    ``first``: the stage (name, total) shown at once, before its first report (with the time
    elapsed, so that a compile or a slow first segment is seen to be under way)."""
    from rich.console import Console
    console = sys.stderr is not None and Console(stderr=True)
    if not (show and console and console.is_terminal):
        yield None
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn, TimeRemainingColumn
    with Progress("[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), TimeRemainingColumn(), console=console, transient=True) as bar:
        tasks = {}

        def progress(stage, done, total):
            if stage not in tasks:
                tasks[stage] = bar.add_task(stage, total=total)
            bar.update(tasks[stage], completed=done)
        if first is not None:
            progress(first[0], 0, first[1])
            bar.refresh()
        yield progress


def check_draws(checked):
    """Every draw of a sweep, checked, with a progress bar when that takes a while; the runs
    the check built, when it keeps them (:class:`ddmr.sweep.run.BuiltRuns`)."""
    n = checked.sweep.draws * len(checked.sweep.controllers)
    if n < 20_000 or not sys.stdout.isatty():
        return checked.check_draws(parallel=True, keep=True)
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn
    with Progress("[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(),
                  TimeRemainingColumn(), transient=True) as bar:
        task = bar.add_task("checking the draws", total=None)
        return checked.check_draws(progress=lambda k, total: bar.update(task, advance=k, total=total),
                                   parallel=True, keep=True)


def parse_formats(text: str) -> tuple[str, ...]:
    """``--format png``, ``--format pdf`` or ``--format png,pdf``."""
    from ..analysis.plots import FIGURE_FORMATS
    formats = tuple(dict.fromkeys(f.strip().lower() for f in text.split(",") if f.strip()))
    bad = [f for f in formats if f not in FIGURE_FORMATS]
    if bad or not formats:
        raise UserError(f"--format must be png, pdf or png,pdf, got {text!r}")
    return formats

