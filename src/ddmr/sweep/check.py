"""Checking a sweep file completely before anything runs: ``ddmr validate`` and ``ddmr sweep``.

In order, each step only once the ones before it pass (each one's problems would make
the next ones' meaningless): the file and its keys; the run bound (from the counts); the
base scenario; the memory and disk bounds (estimated from the file alone); every key path
against the resolved base; and the scenario of every draw with every controller.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from ..scenario.load import ScenarioError, read_toml
from . import budget
from .run import check_draws, check_keys, resolve_base
from .spec import Column, Sweep, parse_sweep

#: The top-level keys that make a TOML file a sweep file for ``ddmr validate`` (a scenario
#: file has neither).
SWEEP_MARKERS = ("scenario", "parameters")


def is_sweep_document(doc) -> bool:
    """Whether a parsed TOML document is a sweep file: it has a top-level ``scenario`` or
    ``parameters`` (keys no scenario file has)."""
    return isinstance(doc, dict) and any(k in doc for k in SWEEP_MARKERS)


@dataclasses.dataclass(frozen=True)
class CheckedSweep:
    """A sweep file whose keys, bounds and base are checked (the draws: :meth:`check_draws`)."""

    source: str
    sweep: Sweep
    resolved: dict
    estimate: budget.Estimate
    columns: dict[str, Column]

    def check_draws(self, progress=None, *, parallel: bool = False, keep: bool = False):
        """:func:`ddmr.sweep.run.check_draws`: ``None``, or with ``keep`` the runs it built."""
        return check_draws(self.sweep, self.resolved, self.columns, source=self.source, progress=progress,
                           parallel=parallel, keep=keep)


def load_checked(path: Path | str, *, chunk_size: int, data: dict | None = None,
                 free_bytes: int | None = None) -> CheckedSweep:
    """Read ``path`` (or take its parsed ``data``) and check all but the draws.

    Raises :class:`ScenarioError`, one ``FILE: ...`` line per problem.
    """
    path = Path(path)
    source = str(path)
    sweep = parse_sweep(read_toml(path) if data is None else data, source=source, sweep_dir=path.parent)
    quick = budget.quick_problems(sweep)
    if quick:
        raise ScenarioError([f"{source}: {p}" for p in quick])
    base_path = path.parent / sweep.scenario
    resolved = resolve_base(read_toml(base_path), source=str(base_path), base_dir=base_path.parent)
    est = budget.estimate(sweep, resolved, chunk_size=chunk_size)
    over = budget.problems(est, free_bytes=free_bytes)
    if over:
        raise ScenarioError([f"{source}: {est.runs:,} runs {p}" for p in over])
    from .spec import draw_columns
    columns = draw_columns(sweep)
    check_keys(sweep, resolved, columns, source=source)
    return CheckedSweep(source, sweep, resolved, est, columns)
