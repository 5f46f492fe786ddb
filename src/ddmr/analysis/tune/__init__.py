"""``ddmr tune``: a velocity loop's gains chosen by Optuna over a robustness set, on the batch engine.

Each candidate (a value of every tuned gain) runs the robustness set: the sweep file's draws
(``runs``, ``seed``, ``parameters``: payloads, mismatch, noise, encoders, delay) applied to
the scenario, all through :func:`ddmr.sim.batch.simulate_batch`. Its score [m]::

    J = p95(e) + w_sat · mean(s) + w_chat · mean(min(1, TV / TV_chatter))

with ``e`` each run's ``max_position_error_late_m`` (a diverged run counts
:data:`DIVERGED_ERROR_M`), ``s`` its ``supply_saturated_fraction``, ``TV`` its
``control_total_variation_v_per_s`` and ``TV_chatter = 0.1 f_c · 2 U_max`` the rate at which
``ddmr run`` warns of chatter (the inputs swinging across their whole range on a tenth of the
samples); ``w_sat``, ``w_chat`` default to 1 cm each (``--penalty-saturation``,
``--penalty-chatter``). With ``--objectives error,energy`` the second objective is the mean
``electrical_energy_j`` [J] and the sampler NSGA-II: the result is a Pareto front.

Before a candidate is simulated, ``ddmr analyze``'s linearisation (:mod:`ddmr.analysis.stability`)
of the sampled loop at the scenario's period and the reference's largest speed prunes it
when its spectral radius is at least 1 (for a switching law that has no linearisation,
nothing is pruned). The search space: every gain the loop declares ``log=True`` and the
scenario does not set to 0 (a gain at 0 is off and stays off unless ``--range`` gives it a
range), a sub-table's too (``[controller.pid.angular]``: ``angular.kp``, ...), on a log
scale from 1/30 to 30 times the scenario's value (within the declared bounds), or the
ranges given with ``--range KEY=LO:HI``; a filter time constant of a sampled loop from one
control period up. A candidate ``ddmr run`` would refuse (a filter in use shorter than the
control period, e.g. the PID's anti-windup ``T_t = sqrt(kd/ki)``) is pruned before it is
simulated (:meth:`Robust.invalid`), so the best trial is always a valid one. The
scenario's own gains are the first trial.

The study lives in ``DIR/study.db`` (SQLite), a results directory like any other ddmr
writes (:mod:`ddmr.analysis.outputs`: claimed, locked while the study runs, every file in its
manifest or journal). ``ddmr tune --resume DIR`` continues it, after checking every file
the study depends on against ``tune.json``: the scenario file, the sweep file, what they
resolve to (a waypoint file's points included) and a user's velocity-loop file.

Its modules: :mod:`.space` (the gains tuned and their ranges), :mod:`.study` (the
robustness set, the score, the Optuna study and its results) and :mod:`.settings`
(``tune.json``, new and resumed).
"""

from .settings import MAX_HELD_OUT, SETTINGS, check_dependencies, dependencies, load_settings, new_settings
from .space import RANGE_FACTOR, Knob, TuneError, knobs, not_tuned, parse_ranges, period_bounded
from .study import (DIVERGED_ERROR_M, HELD_OUT_SEED_OFFSET, STUDY, Robust, best_trial, finish, make_sampler,
                    robustness_set, run_study, score)

__all__ = ["DIVERGED_ERROR_M", "HELD_OUT_SEED_OFFSET", "MAX_HELD_OUT", "RANGE_FACTOR", "SETTINGS", "STUDY", "Knob",
           "Robust", "TuneError", "best_trial", "check_dependencies", "dependencies", "finish", "knobs", "load_settings",
           "make_sampler", "new_settings", "not_tuned", "parse_ranges", "period_bounded", "robustness_set",
           "run_study", "score"]
