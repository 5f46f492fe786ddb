"""What ``ddmr compare`` made (:class:`Outcome`) and what it says of it: ``ranking.json``,
``ranking.csv``, the notes, the runs' warnings grouped, the ranking table and its title."""

from __future__ import annotations

import csv
import dataclasses
import math
import re
from pathlib import Path

from ... import __version__
from ...sim.batch import METRIC_KEYS
from ..metrics import METRIC_UNITS
from .planning import Plan
from .ranking import (DEFAULT_RANK_BY, IDEAL_LABEL, LARGER_IS_BETTER, SWEEP_FRACTIONS, SWEEP_STATS, ideal_note,
                      is_ideal, rank_value)


@dataclasses.dataclass
class Outcome:
    """What ``ddmr compare`` made: the ranked records, the runs drawn, the directory written."""

    records: list[dict]
    runs: list                             # RunData of each combination's single run, in the order given
    target: object
    rank_by: str
    plan: Plan


# ---------------------------------------------------------------------------- ranking.json / .csv

def plan_description(p: Plan) -> dict:
    s = p.base.simulation
    out = dict(scenario=str(p.scenario_path), name=p.base.name, set=p.overrides, mode=s.mode,
               control_period_s=s.control_period_s, duration_s=s.duration_s,
               metric_settings=p.base.metrics.model_dump())
    if p.sweep is not None:
        sw = p.sweep.sweep
        out["sweep"] = dict(file=p.sweep.path, draws=sw.draws, runs=sw.runs, seed=sw.seed,
                            parameters={k: d.model_dump(mode="json") for k, d in sw.parameters.items()},
                            base="the scenario above with each combination (the sweep file's own scenario "
                                 "and controllers are not used)")
    return out


def ranking_document(o: Outcome) -> dict:
    """``ranking.json``: what was compared, how it is ranked, and the records, best first."""
    return dict(ddmr_version=__version__, compared=plan_description(o.plan), rank_by=o.rank_by,
                rank_by_unit=rank_unit(o.rank_by), order=ranked_by_text(o),
                controllers=[r["controller"] for r in o.records], notes=notes(o),
                warnings=[dict(warning=w, controllers=c) for w, c in grouped_warnings(o)],
                skipped=[dict(controller=cid, problems=[_reason(p, o.plan.scenario_path) for p in ps])
                         for cid, ps in o.plan.skipped], records=o.records)


def csv_columns(sweep: bool) -> list[str]:
    cols = ["rank", "controller", "tracking", "velocity_loop", "status", "wall_time_s", *METRIC_KEYS]
    if sweep:
        cols += ["sweep_runs", *SWEEP_FRACTIONS, "sweep_wall_time_s", "sweep_wall_time_per_run_s",
                 *[f"{q}_{k}" for q in SWEEP_STATS for k in METRIC_KEYS]]
    return cols + ["warnings", "reason", "ideal_wheels"]


def _csv_value(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return format(v, ".17g")
    return str(v)


def write_csv(path: Path, records: list[dict], *, sweep: bool) -> None:
    """``ranking.csv``: one row per record (numbers to 17 digits, exact; empty: none)."""
    cols = csv_columns(sweep)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(cols)
        for r in records:
            row = {**r["metrics"], **{k: r[k] for k in ("rank", "controller", "tracking", "velocity_loop",
                                                          "status", "wall_time_s", "reason")},
                   "warnings": " | ".join(r["warnings"]), "ideal_wheels": r.get("ideal_wheels", is_ideal(r))}
            s = r.get("sweep")
            if s is not None:
                row.update(sweep_runs=s["runs"], captured_fraction=s["captured_fraction"],
                           diverged_fraction=s["diverged_fraction"], sweep_wall_time_s=s["wall_time_s"],
                           sweep_wall_time_per_run_s=s["wall_time_per_run_s"])
                row.update({f"{q}_{k}": rank_value(r, f"{q}_{k}") for q in SWEEP_STATS for k in METRIC_KEYS})
            w.writerow([_csv_value(row.get(c)) for c in cols])


def _reason(problem: str, path: Path) -> str:
    """A problem of the scenario with a combination, without the scenario's name in front."""
    for head in (f"{path}: ", f"{path.name}: "):
        if problem.startswith(head):
            return problem[len(head):]
    return problem


def notes(o: Outcome) -> list[str]:
    """What the command says about the ranking besides the runs' warnings, one line each:
    the combinations skipped (one line per reason, naming each), the ideal-wheel ones ranked
    apart, those without the sweep, a ranking without values."""
    out = []
    if o.plan.sweep is not None:
        single = [c.id for c in o.plan.combos if not c.sweeps]
        if single:
            out.append(f"{', '.join(single)}: {'runs' if len(single) == 1 else 'run'} only in the single-run engine, "
                       "so without the sweep (its statistics are blank; ranked after those with a value)")
    why: dict[str, list[str]] = {}
    for cid, problems in o.plan.skipped:
        why.setdefault("; ".join(_reason(p, o.plan.scenario_path) for p in problems), []).append(cid)
    for reason, cids in why.items():
        out.append(f"{', '.join(cids)}: skipped, {'it does' if len(cids) == 1 else 'they do'} not fit the scenario: "
                   f"{reason}")
    if any(r.get("ideal_wheels") for r in o.records):
        kind = o.plan.base.actuator.kind
        out.append(ideal_note("torque-driven" if kind == "torque" else "motor-driven"))
    values = [rank_value(r, o.rank_by) for r in o.records]
    if len(values) > 1 and all(v is None or not math.isfinite(v) for v in values):
        out.append(f"no combination has a value of {o.rank_by} (e.g. no run captured the path, or had "
                   "that payload landing): the ranking keeps the order given, diverged runs last")
    return out


#: A number in a warning (not a digit of a name such as ``k1_v``).
_NUMBER = re.compile(r"(?<![\w.])\d+(?:\.\d+)?(?:e[-+]?\d+)?(?![\w.]*\w)")


def grouped_warnings(o: Outcome, *, divergences: bool = True) -> list[tuple[str, list[str]]]:
    """The runs' warnings and (``divergences``) why a run diverged, each said once:
    ``(text, combinations)``. Warnings
    that differ only in their numbers are one, each number that differs given as its range
    (``18.1–35.2 times per second``); the records keep each run's own text."""
    groups: dict[tuple, list] = {}
    for r in o.records:
        for text in [*r["warnings"], *([r["reason"]] if divergences and not r["ok"] and r["reason"] else [])]:
            pieces = _NUMBER.split(text)
            groups.setdefault(tuple(pieces), []).append((r["controller"], _NUMBER.findall(text)))
    out = []
    for pieces, members in groups.items():
        text = pieces[0]
        for i, piece in enumerate(pieces[1:]):
            tokens = [m[1][i] for m in members]
            lo, hi = min(tokens, key=float), max(tokens, key=float)
            text += (lo if float(lo) == float(hi) else f"{lo}–{hi}") + piece
        out.append((text, list(dict.fromkeys(c for c, _ in members))))
    return out


# ---------------------------------------------------------------------------- the table

def _g(v, fmt: str = ".4g") -> str:
    return "–" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)


def table_columns(o: Outcome) -> list[tuple[str, object]]:
    """(header, value of a record) of the ranking table, the terminal's and the report's."""
    late = o.plan.base.metrics.late_after_s
    cols: list[tuple[str, object]] = []
    shown = {"max_position_error_late_m", "capture_time_s", "wall_time_s"} | (
        {f"p50_{DEFAULT_RANK_BY}", f"p95_{DEFAULT_RANK_BY}", *SWEEP_FRACTIONS, "sweep_wall_time_per_run_s"}
        if o.plan.sweep is not None else {"e_y_rms", "tau_R_peak_nm", "electrical_energy_j"})
    if o.rank_by not in shown:
        cols.append((f"{o.rank_by} [{rank_unit(o.rank_by)}] (ranked)",
                     lambda r: _g(rank_value(r, o.rank_by))))
    if o.plan.sweep is not None:
        cols += [("captured", lambda r: _g((r["sweep"] or {}).get("captured_fraction"), ".3f")),
                 ("diverged", lambda r: _g((r["sweep"] or {}).get("diverged_fraction"), ".3f")),
                 (f"p50 max err after {late:g} s [m]", lambda r: _g(rank_value(r, f"p50_{DEFAULT_RANK_BY}"))),
                 ("p95 [m]", lambda r: _g(rank_value(r, f"p95_{DEFAULT_RANK_BY}"))),
                 ("per run [ms]", lambda r: _g(r["sweep"] and 1e3 * r["sweep"]["wall_time_per_run_s"], ".3g"))]
    cols += [(f"{'single run: ' if o.plan.sweep else ''}max err after {late:g} s [m]",
              lambda r: _g(r["metrics"]["max_position_error_late_m"])),
             ("capture [s]", lambda r: _g(r["metrics"]["capture_time_s"]))]
    if o.plan.sweep is None:            # (a sweep's table is wide enough: these are in ranking.*)
        cols += [("e_y rms [m]", lambda r: _g(r["metrics"]["e_y_rms"])),
                 ("peak τ_R [N m]", lambda r: _g(r["metrics"]["tau_R_peak_nm"])),
                 ("energy [J]", lambda r: _g(r["metrics"]["electrical_energy_j"]))]
    cols += [("run [s]", lambda r: _g(r["wall_time_s"], ".3g")),
             ("warnings", lambda r: str(len(r["warnings"])))]
    return cols


def rank_unit(name: str) -> str:
    key = name[4:] if name.startswith(("p50_", "p95_")) else name
    return "s" if "wall_time" in key else METRIC_UNITS.get(key, "-")


def ranked_by_text(o: Outcome) -> str:
    order = "largest first" if o.rank_by in LARGER_IS_BETTER else "smallest first"
    extra = "; fewer diverged draws first" if o.plan.sweep is not None else ""
    return (f"ranked by {o.rank_by} [{rank_unit(o.rank_by)}], {order}; a diverged single run last"
            f"{extra}")


def ranking_table(o: Outcome):
    """The ranking as a :class:`rich.table.Table`."""
    from rich import box
    from rich.table import Table
    from rich.text import Text               # plain text: "[m]" is no markup
    table = Table(title=Text(f"ddmr compare: {title(o)}"), caption=Text(ranked_by_text(o)), box=box.SIMPLE_HEAD,
                  title_justify="left", caption_justify="left")
    cols = table_columns(o)
    table.add_column("#", justify="right")
    table.add_column("controller")
    table.add_column("status")
    for head, _ in cols:
        table.add_column(Text(head), justify="right")
    for k, r in enumerate(o.records):
        if r.get("ideal_wheels") and (k == 0 or not o.records[k - 1].get("ideal_wheels")):
            if k > 0:
                table.add_section()
            table.add_row("", Text(IDEAL_LABEL, style="italic"), *[""] * (len(cols) + 1))    # ranked apart
        table.add_row(*(Text(v) for v in (str(r["rank"]), r["controller"], r["status"], *[fn(r) for _, fn in cols])))
    return table


def title(o: Outcome, *, sweep: bool = True) -> str:
    """What is compared, in words (``sweep=False``: the single runs only, for their plots)."""
    ids = [c.id for c in o.plan.combos]
    what = " vs ".join(ids) if len(ids) <= 4 else f"{len(ids)} controllers (tracking law + velocity loop)"
    s = o.plan.base.simulation
    mode = ((f"{1e-3 / s.control_period_s:g} kHz" if s.control_period_s <= 1e-3 else f"{1 / s.control_period_s:.4g} Hz")
            + " sampled" if s.mode == "sampled" else "continuous-time controller")
    on = f"on {o.plan.base.name or o.plan.scenario_path.name} ({mode}, {s.duration_s:g} s)"
    if sweep and o.plan.sweep is not None:
        on += f" and {o.plan.sweep.draws:,} draws of {Path(o.plan.sweep.path).name}"
    return f"{what} {on}"
