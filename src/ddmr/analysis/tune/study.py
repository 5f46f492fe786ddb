"""The study of ``ddmr tune``: the robustness set (:class:`Robust`), a candidate's score,
the Optuna study run or continued, and its results (tuned.toml, tuning.json, report.html)."""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path

import numpy as np

from .space import Knob, TuneError, not_tuned

DIVERGED_ERROR_M = 10.0            # the error a diverged run counts [m]
STUDY = "study.db"
HELD_OUT_SEED_OFFSET = 1_000_003   # the held-out draws: the sweep's seed plus this


class Robust:
    """The robustness set of one study: the runs of the sweep's draws, built once; a
    candidate's gains replace the velocity loop of every run."""

    def __init__(self, scenario_path: Path, overrides, sweep_path: Path, loop: str, *, seed_offset: int = 0,
                 runs: int | None = None):
        from ...control.user import absolute_spec
        from ...scenario.load import apply_overrides, load_scenario, read_toml
        from ...sweep.run import build_runs, resolve_base
        from ...sweep.spec import draw_columns, parse_sweep
        self.loop = loop = absolute_spec(loop, Path(scenario_path).parent)     # a user's FILE.py:CLASS too
        raw = read_toml(scenario_path)
        doc = apply_overrides(raw, list(overrides) + [f'controller.velocity_loop="{loop}"'])
        self.scenario = load_scenario(scenario_path, list(overrides) + [f'controller.velocity_loop="{loop}"'])
        sweep = parse_sweep(read_toml(sweep_path), source=str(sweep_path), sweep_dir=Path(sweep_path).parent)
        update = {"seed": sweep.seed + seed_offset}
        if runs is not None:
            update["runs"] = int(runs)
        self.sweep = sweep.model_copy(update=update)
        self.resolved = resolved = resolve_base(doc, source=str(scenario_path), base_dir=Path(scenario_path).parent)
        columns = draw_columns(self.sweep)
        n = self.sweep.runs
        values = {k: col.take(0, n) for k, col in columns.items()}
        from ...scenario.keys import KeyPathError
        try:
            self.runs = build_runs(resolved, loop, values, first=0, count=n)
        except KeyPathError as exc:      # a key of the robustness set the scenario does not have
            raise TuneError(f"--robust {sweep_path}: {exc} (in the scenario {scenario_path})") from None
        self.section = self.scenario.controller.loop_section().model_dump()
        self.loop_class = self.scenario.controller.loop_class
        self.period = float(self.scenario.simulation.control_period_s)

    def _velocity(self, gains: dict[str, float]):
        cls = self.loop_class
        values = {**self.section}
        for key, value in gains.items():          # ``angular.kp``: a key of a sub-table
            head, dot, tail = key.partition(".")
            if dot:
                values[head] = {**values[head], tail: value}
            else:
                values[key] = value
        return cls.from_section(values) if hasattr(cls, "from_section") else cls(**values)

    def with_gains(self, gains: dict[str, float]):
        """The runs with the velocity loop's section updated by ``gains``."""
        from ...control.tracking import TrackingController
        velocity = self._velocity(gains)
        return [(scenario, dataclasses.replace(spec, controller=TrackingController(
            kinematic=spec.controller.kinematic, velocity=velocity))) for scenario, spec in self.runs]

    def base_spec(self, gains: dict[str, float]):
        """The scenario itself (no draw) with ``gains``."""
        from ...control.tracking import TrackingController
        from ...scenario.build import build
        spec = build(self.scenario)
        return dataclasses.replace(spec, controller=TrackingController(kinematic=spec.controller.kinematic,
                                                                        velocity=self._velocity(gains)))

    def invalid(self, gains: dict[str, float]) -> str | None:
        """Why a scenario with ``gains`` would not run (``ddmr run`` refuses it), or None: a
        gain out of its bounds, or a filter time constant (``derivative_filter_s``, the PID's
        anti-windup ``T_t = sqrt(T_i T_d)``, an SMC filter) shorter than the control period of
        a sampled loop."""
        try:
            velocity = self._velocity(gains)
        except (TypeError, ValueError) as exc:
            return str(exc)
        if self.scenario.simulation.mode != "sampled":
            return None
        limit, field = velocity.sample_period_limit_s(named=True)
        if self.period > limit * (1 + 1e-12):
            return (f"controller.{self.loop_class.name}.{field}: {limit:.4g} s, shorter than the control period "
                    f"{self.period:g} s")
        return None

    def evaluate(self, gains: dict[str, float]) -> dict:
        """The robustness set's metrics with ``gains`` (arrays, one entry per run)."""
        from ...sweep.run import simulate_runs
        return simulate_runs(self.with_gains(gains))


def score(metrics: dict, *, u_max: float, period_s: float, w_sat: float, w_chat: float) -> dict:
    """The objective's parts of one candidate's metrics (see :mod:`ddmr.analysis.tune`)."""
    e = np.where(metrics["ok"], metrics["max_position_error_late_m"], DIVERGED_ERROR_M)
    e = np.where(np.isfinite(e), e, DIVERGED_ERROR_M)
    ok = metrics["ok"]              # (a run that diverged: saturated and chattering all along, no energy)
    sat = np.where(ok, np.nan_to_num(metrics["supply_saturated_fraction"], nan=1.0), 1.0)
    tv_chatter = 0.1 / period_s * 2.0 * u_max
    chat = np.where(ok, np.minimum(1.0, np.nan_to_num(metrics["control_total_variation_v_per_s"], nan=tv_chatter)
                                   / tv_chatter), 1.0)
    energy = np.where(ok, np.nan_to_num(metrics["electrical_energy_j"], nan=0.0), 0.0)
    p95 = float(np.percentile(e, 95))
    return dict(p95_error_m=p95, mean_saturated=float(sat.mean()), mean_chatter=float(chat.mean()),
                diverged_fraction=float(1.0 - np.mean(metrics["ok"])), mean_energy_j=float(energy.mean()),
                objective=p95 + w_sat * float(sat.mean()) + w_chat * float(chat.mean()))


def _unstable(loop_gains, robust: Robust, speed: float) -> float | None:
    """The spectral radius of the candidate's loop on the scenario itself (no draw),
    linearised as ``ddmr analyze`` does (None: not analysable)."""
    from .. import stability
    try:
        m = stability.linearise(robust.base_spec(loop_gains), speed_m_s=speed)
    except (stability.AnalysisError, ValueError, np.linalg.LinAlgError):
        return None
    return stability.spectral_radius(m)


def make_sampler(name: str, objectives: int, seed: int):
    import optuna
    if objectives > 1:
        return optuna.samplers.NSGAIISampler(seed=seed)
    if name == "cmaes":
        try:
            import cmaes  # noqa: F401
        except ImportError:
            raise TuneError("--sampler cmaes needs the cmaes package: pip install cmaes") from None
        return optuna.samplers.CmaEsSampler(seed=seed)
    return optuna.samplers.TPESampler(seed=seed)


def robustness_set(settings: dict) -> Robust:
    """The study's robustness set (every draw validated and built: a bad one is a
    :class:`ddmr.scenario.ScenarioError` naming it)."""
    return Robust(Path(settings["scenario"]), settings["set"], Path(settings["sweep"]), settings["loop"])


def run_study(settings: dict, directory: Path, *, trials: int, progress=None, robust: Robust | None = None) -> dict:
    """Run (or continue) the study of ``settings`` in ``directory`` until it holds ``trials``
    finished trials; write tuned.toml, tuning.json and report.html. Returns tuning.json's
    document. ``progress(done, total, best)`` after each trial."""
    import optuna
    from .. import stability
    from ..outputs import record_file
    # ERROR: a Ctrl-C in a trial is not logged with optuna's traceback ("Trial N failed ...")
    optuna.logging.set_verbosity(optuna.logging.ERROR)
    robust = robustness_set(settings) if robust is None else robust
    ks = [Knob(**k) for k in settings["knobs"]]
    n_obj = len(settings["objectives"])
    u_max = robust.runs[0][1].plant.input_limit
    speed = stability.default_speed(robust.runs[0][1])
    storage = f"sqlite:///{(directory / STUDY).resolve()}"
    try:
        study = optuna.create_study(study_name="ddmr", storage=storage, load_if_exists=True,
                                    directions=["minimize"] * n_obj,
                                    sampler=make_sampler(settings["sampler"], n_obj, settings["seed"]))
    except Exception as exc:           # noqa: BLE001 - a damaged database: SQLAlchemy's or optuna's error
        if isinstance(exc, TuneError):
            raise
        raise TuneError(f"{directory / STUDY}: cannot open the study ({exc.__class__.__name__}: "
                        f"{str(exc).splitlines()[0][:120] if str(exc) else ''}); start a new one") from None
    if not study.trials:
        study.enqueue_trial({k.key: k.start for k in ks})
    analysable = [True]
    t0 = time.perf_counter()

    def objective(trial):
        gains = {k.key: trial.suggest_float(k.key, k.low, k.high, log=k.log) for k in ks}
        why = robust.invalid(gains)
        if why is not None:             # a scenario ddmr run refuses: pruned before it is simulated
            trial.set_user_attr("invalid", why)
            raise optuna.TrialPruned()
        if analysable[0]:
            rho = _unstable(gains, robust, speed)
            if rho is None:
                analysable[0] = False
            elif rho >= 1.0:
                trial.set_user_attr("spectral_radius", rho)
                raise optuna.TrialPruned()
        parts = score(robust.evaluate(gains), u_max=u_max, period_s=robust.period,
                      w_sat=settings["penalty_saturation_m"], w_chat=settings["penalty_chatter_m"])
        for k, v in parts.items():
            trial.set_user_attr(k, v)
        return parts["objective"] if n_obj == 1 else (parts["objective"], parts["mean_energy_j"])

    def done():
        return sum(t.state in (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
                   for t in study.trials)

    def callback(study_, trial):
        record_file(directory, STUDY)              # the study as ddmr left it (its manifest's journal)
        if progress is not None:
            best = min((t.values[0] for t in study_.trials if t.state == optuna.trial.TrialState.COMPLETE),
                       default=math.nan)
            progress(done(), trials, best)
    remaining = trials - done()
    try:
        if remaining > 0:
            study.optimize(objective, n_trials=remaining, callbacks=[callback])
    finally:
        record_file(directory, STUDY)
    wall = time.perf_counter() - t0
    return finish(settings, directory, study, robust, ks, wall=wall, analysable=analysable[0])


def best_trial(study, n_obj: int, valid=None):
    """The best trial (single objective), or the front's trial of least error; with
    ``valid`` (a trial -> bool), the best of those it accepts (a study begun before the
    period rule pruned may hold complete trials ``ddmr run`` refuses)."""
    import optuna
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if not complete:
        raise TuneError("no trial completed: every candidate was pruned (unstable, or a filter shorter than the "
                        "control period: tuning.json's trials say which); widen the ranges (--range)")
    if n_obj == 1:
        order = sorted(complete, key=lambda t: (t.values[0], t.number))
    else:
        front = {t.number for t in study.best_trials}
        order = sorted(complete, key=lambda t: (t.number not in front, t.values[0], t.number))
    for t in order:
        if valid is None or valid(t):
            return t
    raise TuneError("no complete trial gives a scenario ddmr run accepts (every one has a filter shorter than the "
                    "control period); widen the ranges (--range)")


def finish(settings, directory: Path, study, robust: Robust, ks, *, wall: float, analysable: bool) -> dict:
    """tuned.toml, tuning.json and report.html of a finished study."""
    import optuna
    from ...scenario.keys import set_key, parse_key
    from ...scenario.load import apply_overrides, read_toml, validate_data
    from ..outputs import atomic_file
    from ..run import resolved_toml
    from ...scenario.load import ScenarioError
    n_obj = len(settings["objectives"])
    start = {k.key: k.start for k in ks}
    scenario_path = Path(settings["scenario"])
    made = {}

    def valid(trial) -> bool:           # the scenario with its gains is one ddmr run accepts
        gains = {k.key: trial.params[k.key] for k in ks}
        if robust.invalid(gains) is not None:
            return False
        doc = apply_overrides(read_toml(scenario_path),
                              list(settings["set"]) + [f'controller.velocity_loop="{settings["loop"]}"'])
        for k, v in gains.items():
            set_key(doc, parse_key(f"controller.{robust.loop_class.name}.{k}"), float(v))
        try:
            made[trial.number] = validate_data(doc, source="tuned", base_dir=scenario_path.parent)
        except ScenarioError:
            return False
        return True
    best = best_trial(study, n_obj, valid)
    gains = {k.key: best.params[k.key] for k in ks}
    tuned = made[best.number]
    atomic_file(directory / "tuned.toml", lambda p: p.write_text(resolved_toml(tuned)), root=directory)
    # held out: fresh draws of the same distributions, the starting and the tuned gains
    held = Robust(scenario_path, settings["set"], Path(settings["sweep"]), settings["loop"],
                  seed_offset=HELD_OUT_SEED_OFFSET, runs=settings["held_out_runs"])
    u_max = held.runs[0][1].plant.input_limit
    kw = dict(u_max=u_max, period_s=held.period, w_sat=settings["penalty_saturation_m"],
              w_chat=settings["penalty_chatter_m"])
    held_metrics = {"start": held.evaluate(start), "tuned": held.evaluate(gains)}
    held_scores = {name: score(m, **kw) for name, m in held_metrics.items()}
    states = optuna.trial.TrialState
    trials = [dict(number=t.number, state=t.state.name.lower(), params=t.params,
                   values=list(t.values) if t.values else None, **{k: v for k, v in t.user_attrs.items()})
              for t in study.trials]
    try:
        import warnings
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            importance = {k: float(v) for k, v in optuna.importance.get_param_importances(
                study, target=lambda t: t.values[0]).items()}
    except (RuntimeError, ValueError, ZeroDivisionError):
        importance = None
    out = dict(scenario=settings["scenario"], set=settings["set"], sweep=settings["sweep"], loop=settings["loop"],
               objectives=settings["objectives"], sampler=settings["sampler"], seed=settings["seed"],
               knobs=[dataclasses.asdict(k) for k in ks], start=start, best=gains,
               best_trial=best.number, best_values=list(best.values), best_parts=dict(best.user_attrs),
               trials_complete=sum(t.state == states.COMPLETE for t in study.trials),
               trials_pruned=sum(t.state == states.PRUNED for t in study.trials),
               trials_invalid=sum(t.state == states.PRUNED and "invalid" in t.user_attrs for t in study.trials),
               not_tuned=not_tuned(robust.scenario, ks),
               pruning="by ddmr analyze's spectral radius" if analysable else
               "none: the loop has no linearisation (a switching law)",
               robustness_runs=robust.sweep.runs, wall_time_s=wall,
               time_per_trial_s=wall / max(1, len(study.trials)),
               held_out=dict(runs=held.sweep.runs, seed=held.sweep.seed, start=held_scores["start"],
                             tuned=held_scores["tuned"]),
               pareto=[dict(number=t.number, values=list(t.values), params=t.params) for t in study.best_trials]
               if n_obj > 1 else None, importance=importance, trials=trials)
    atomic_file(directory / "tuning.json", lambda p: p.write_text(json.dumps(out, indent=2, default=float) + "\n"), root=directory)
    from ..tune_report import build
    atomic_file(directory / "report.html", lambda p: p.write_text(build(out, held_metrics), encoding="utf-8"), root=directory)
    return out
