"""The plan of ``ddmr compare``: every combination's scenario, --rank-by and the sweep file,
checked before the output directory is claimed."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from .controllers import CompareError, combination_id, combination_overrides, combinations
from .ranking import SWEEP_STATS, check_rank_by


#: Runs of one batch-engine call in a sweep (as ``ddmr sweep``'s default chunk).
CHUNK_SIZE = 256


@dataclasses.dataclass
class Combination:
    """One combination, its scenario validated and built."""

    track: str
    loop: str
    overrides: list[str]                   # the --set overrides, then the combination's
    scenario: object
    spec: object
    doc: dict                              # the scenario document with the overrides
    resolved: dict | None = None          # that, every default filled in: the sweep's base (with --sweep)

    @property
    def sweeps(self) -> bool:
        """Whether its tracking law runs in the batch engine (NMPC runs only in the single-run one)."""
        from ...control.protocol import get_tracking
        return not get_tracking(self.track).single_run_only

    @property
    def id(self) -> str:
        return combination_id(self.track, self.loop)


@dataclasses.dataclass
class SweepPlan:
    path: str
    sweep: object                          # the Sweep, its controllers one per combination
    columns: dict
    estimate: object

    @property
    def draws(self) -> int:
        return self.sweep.draws


@dataclasses.dataclass
class Plan:
    """Everything checked before the output directory is claimed."""

    scenario_path: Path
    overrides: list[str]
    combos: list[Combination]
    rank_by: str
    base: object                           # SCENARIO with --set (its own controller)
    sweep: SweepPlan | None = None
    #: the combinations that do not fit the scenario (their own problems), skipped: ``(id, problems)``
    skipped: list[tuple[str, list[str]]] = dataclasses.field(default_factory=list)


def combination_problems(problems: dict[str, list[str]]) -> list[str]:
    """One line per problem: a problem of every combination once, the others named by combination."""
    lists = list(problems.values())
    shared = [p for p in lists[0] if all(p in ps for ps in lists)] if len(lists) > 1 else []
    out = list(shared)
    for cid, ps in problems.items():
        out += [f"--controllers {cid}: {p}" for p in ps if p not in shared]
    return list(dict.fromkeys(out))


def _user_sections(raw: dict, base_dir: Path) -> dict[str, str]:
    """``{key: section}``: the section of the file's own velocity loop and tracking law
    (``key`` ``velocity_loop`` or ``tracking``) where that is a user's ``FILE.py:CLASS`` (its
    class's ``name``)."""
    from ...control.user import resolve_loop, resolve_tracking
    c = raw.get("controller") if isinstance(raw.get("controller"), dict) else {}
    out = {}
    for key, resolve in (("velocity_loop", resolve_loop), ("tracking", resolve_tracking)):
        spec = c.get(key)
        if isinstance(spec, str) and ":" in spec:
            try:
                out[key] = resolve(spec, base_dir).name
            except ValueError:
                pass                    # the file's own problem: its validation reports it
    return out


def _without(doc: dict, sections: dict[str, str], running: dict[str, str], base_dir: Path) -> dict:
    """``doc`` without the file's own user parts' ``sections`` where another part runs
    (``running``: ``{key: spec}`` of the combination; a scenario may hold only the sections
    of the user's parts that run)."""
    from ...control.user import resolve_loop, resolve_tracking
    c = doc.get("controller")
    if not isinstance(c, dict):
        return doc
    drop = set()
    for key, section in sections.items():
        if section not in c:
            continue
        spec = running[key]
        if ":" in spec:
            try:
                resolve = resolve_loop if key == "velocity_loop" else resolve_tracking
                if resolve(spec, base_dir).name == section:
                    continue
            except ValueError:
                continue
        drop.add(section)
    return {**doc, "controller": {k: v for k, v in c.items() if k not in drop}} if drop else doc


def plan(scenario_path, controllers: str, *, overrides=(), sweep_path=None, rank_by: str | None = None) -> Plan:
    """Check everything ``ddmr compare`` is given: the combinations, --rank-by, the scenario
    with each combination, the sweep file, its bounds, keys and base. Raises
    :class:`CompareError` or :class:`ddmr.scenario.ScenarioError` (one line per problem)."""
    from ...scenario.load import ScenarioError, apply_overrides, load_scenario, read_toml, validate_and_build
    pairs = combinations(controllers)
    rank_by = check_rank_by(rank_by, sweep_path is not None)
    path = Path(scenario_path)
    overrides = list(overrides)
    raw = read_toml(path)
    own_sections = _user_sections(raw, path.parent)
    combos, problems = [], {}
    for track, loop in pairs:
        extra = combination_overrides(track, loop)
        try:            # the --set overrides with the combination's: the file's own controller does not run
            doc = _without(apply_overrides(raw, overrides + extra), own_sections,
                           {"velocity_loop": loop, "tracking": track}, path.parent)
            scenario, spec = validate_and_build(doc, source=str(path), base_dir=path.parent)
        except ScenarioError as exc:
            problems[combination_id(track, loop)] = exc.problems
            continue
        combos.append(Combination(track, loop, overrides + extra, scenario, spec, doc))
    if problems and not combos:             # none fits: the scenario's problem (said once where all share it)
        raise ScenarioError(combination_problems(problems))
    # a combination that does not fit the scenario (its controller refuses the control period: an
    # SMC filter shorter than it, NMPC's rate) is skipped; the others run (notes() says which, and why)
    skipped = [(cid, ps) for cid, ps in problems.items()]
    try:
        base = load_scenario(path, overrides)
    except ScenarioError:
        base = combos[0].scenario        # the file's own controller fails with these overrides: it does not run
    from ..run import estimate_run, max_run_memory_bytes
    est = estimate_run(combos[0].scenario)
    if est.memory_bytes > max_run_memory_bytes():
        raise CompareError(f"{path}: simulation.duration_s: one run is {est.describe()}, more than the limit of "
                           f"{max_run_memory_bytes() / 1e9:.2g} GB of memory (half this machine's, at most "
                           "8.6 GB); shorten simulation.duration_s or lengthen simulation.control_period_s")
    from ..run import check_run_work       # the work of each single run, as `ddmr run` bounds it
    for c in combos:
        try:
            check_run_work(c.scenario)
        except ValueError as exc:
            raise CompareError(f"{path}: {combination_id(c.track, c.loop)}: {exc}") from None
    out = Plan(path, overrides, combos, rank_by, base, skipped=skipped)
    if sweep_path is not None:
        out.sweep = _plan_sweep(Path(sweep_path), path, combos)
    _check_late_window(out)
    return out


def _check_late_window(p: Plan) -> None:
    """Refuse to rank by the late window's error where no run has a late window."""
    key = p.rank_by[4:] if p.rank_by.startswith(tuple(f"{q}_" for q in SWEEP_STATS)) else p.rank_by
    drawn = set(p.sweep.sweep.parameters) if p.sweep is not None else set()
    if key != "max_position_error_late_m" or drawn & {"simulation.duration_s", "metrics.late_after_s"}:
        return
    late = p.base.metrics.late_after_s
    end = max(c.scenario.simulation.duration_s for c in p.combos)
    if end < late - 1e-9:            # as the metric's window (ddmr.sim.streaming): t >= late_after_s
        given = f"the default with{'' if p.sweep else 'out'} --sweep when not given"
        raise CompareError(f"--rank-by {p.rank_by} ({given}): "
                           f"the late window is empty: metrics.late_after_s = {late:g} s is "
                           f"after the end of the run (simulation.duration_s = {end:g} s); add --set "
                           f"metrics.late_after_s=SECONDS (at most {end:g}) or rank by another metric")


def _plan_sweep(sweep_path: Path, scenario_path: Path, combos: list[Combination]) -> SweepPlan:
    from ...control.user import absolute_spec
    from ...scenario.keys import format_key, parse_key
    from ...scenario.load import ScenarioError, read_toml
    from ...sweep import budget
    from ...sweep.run import check_keys, resolve_base
    from ...sweep.spec import draw_columns, parse_sweep
    source = str(sweep_path)
    sweep = parse_sweep(read_toml(sweep_path), source=source, sweep_dir=sweep_path.parent)
    for key in sweep.parameters:
        if format_key(parse_key(key)) in ("controller.tracking", "controller.velocity_loop"):
            raise CompareError(f'{source}: parameters."{key}": ddmr compare sets it from --controllers; '
                               "leave it out of the sweep")
    loops = [absolute_spec(c.loop, scenario_path.parent) for c in combos]
    sweep = sweep.model_copy(update={"controllers": loops})      # one entry per combination (may repeat)
    quick = budget.quick_problems(sweep)
    if quick:
        raise ScenarioError([f"{source}: {p}" for p in quick])
    swept = [c for c in combos if c.sweeps]
    if not swept:
        raise CompareError(f"--sweep {source}: every combination runs only in the single-run engine "
                           f"({', '.join(sorted({c.track for c in combos}))}): leave out --sweep")
    for c in swept:
        c.resolved = resolve_base(c.doc, source=str(scenario_path), base_dir=scenario_path.parent)
    est = budget.estimate(sweep, swept[0].resolved, chunk_size=CHUNK_SIZE)
    if est.memory_bytes > budget.MAX_MEMORY_BYTES:
        raise ScenarioError([f"{source}: {p}" for p in budget.problems(est)[:1]])
    columns = draw_columns(sweep)
    for c in swept:
        check_keys(sweep, c.resolved, columns, source=source)
    return SweepPlan(source, sweep, columns, est)
