"""What a ranking is by (``--rank-by``) and its rules: the scenario's robot first, the
ideal-wheel combinations (``LOOP = none``) ranked apart, diverged runs last."""

from __future__ import annotations

import math

from ...sim.batch import METRIC_KEYS
from .controllers import CompareError


#: What a ranking is by, without --rank-by: the largest position error in the late window.
DEFAULT_RANK_BY = "max_position_error_late_m"
#: The statistics over a sweep's runs that ``ranking.*`` holds and --rank-by takes (``p95_KEY``).
SWEEP_STATS = ("p50", "p95")
#: The fractions over a sweep's runs that --rank-by takes; ``captured_fraction`` ranks the largest first.
SWEEP_FRACTIONS = ("captured_fraction", "diverged_fraction")
LARGER_IS_BETTER = ("captured_fraction",)


def rank_choices(sweep: bool) -> list[str]:
    """The names --rank-by takes (with a sweep: also ``p50_KEY``, ``p95_KEY`` and the fractions)."""
    names = [*METRIC_KEYS, "wall_time_s"]
    if sweep:
        names += [f"{q}_{k}" for q in SWEEP_STATS for k in METRIC_KEYS] + [*SWEEP_FRACTIONS,
                                                                             "sweep_wall_time_per_run_s"]
    return names


def default_rank_by(sweep: bool) -> str:
    return f"p95_{DEFAULT_RANK_BY}" if sweep else DEFAULT_RANK_BY


def check_rank_by(name: str | None, sweep: bool) -> str:
    """``name`` (or the default), checked; :class:`CompareError` naming the choices."""
    if name is None:
        return default_rank_by(sweep)
    if name in rank_choices(sweep):
        return name
    keys = ", ".join([*METRIC_KEYS, "wall_time_s"])
    if name in rank_choices(True):
        raise CompareError(f"--rank-by {name}: is over a sweep's runs and needs --sweep SWEEP.toml; "
                           f"without it, one of {keys}")
    raise CompareError(f"--rank-by {name}: unknown metric; expected one of {keys}"
                       + ("; or p50_KEY, p95_KEY (KEY one of those), captured_fraction, diverged_fraction, "
                          "sweep_wall_time_per_run_s" if sweep else
                          "; with --sweep also p50_KEY, p95_KEY, captured_fraction, diverged_fraction"))


def rank_value(record: dict, name: str):
    """The value of ``record`` that ``--rank-by name`` ranks by (``None``: it has none)."""
    if name in METRIC_KEYS:
        return record["metrics"].get(name)
    if name == "wall_time_s":
        return record["wall_time_s"]
    sweep = record.get("sweep") or {}
    if name in SWEEP_FRACTIONS:
        return sweep.get(name)
    if name == "sweep_wall_time_per_run_s":
        return sweep.get("wall_time_per_run_s")
    stat, _, key = name.partition("_")
    entry = (sweep.get("metrics") or {}).get(key)
    return None if entry is None else entry[stat]


#: How the ranking calls the combinations of ideal velocity tracking (``LOOP = none``).
IDEAL_LABEL = "ideal wheels (velocity_loop = none)"


def is_ideal(record: dict) -> bool:
    """Whether a record's robot is ideal velocity tracking (``none``: actuator.kind =
    "velocity", no motors, no dynamics): another robot than the scenario's."""
    return record.get("velocity_loop") == "none"


def ideal_note(motors: str = "motor-driven") -> str:
    return (f"{IDEAL_LABEL}: another robot, the kinematic unicycle without motors or dynamics "
            f"(actuator.kind = \"velocity\"), ranked apart: not ranked with the {motors} ones")


def rank(records: list[dict], rank_by: str) -> list[dict]:
    """``records`` best first, numbered (``rank``) within each robot: the scenario's robot
    first, then the ideal-wheel ones (``LOOP = none``, ``ideal_wheels: true``) ranked among
    themselves. Within each: those whose single run diverged last; with a sweep, then
    those that diverged on fewer draws first; then by ``rank_by`` (smallest first,
    ``captured_fraction`` largest first; no value after every value); ties in the order given."""
    sign = -1.0 if rank_by in LARGER_IS_BETTER else 1.0

    def key(item):
        i, r = item
        v = rank_value(r, rank_by)
        missing = v is None or not math.isfinite(v)
        diverged = (r.get("sweep") or {}).get("diverged_fraction", 0.0)
        return (is_ideal(r), not r["ok"], diverged, missing, 0.0 if missing else sign * v, i)

    out = [dict(r) for _, r in sorted(enumerate(records), key=key)]
    counts = {False: 0, True: 0}
    for r in out:
        counts[is_ideal(r)] += 1
        r["rank"] = counts[is_ideal(r)]
        r["ideal_wheels"] = is_ideal(r)
    return out


def rank_text(record: dict) -> str:
    """The rank as the table, legends and labels show it: ``#2``, or ``ideal #1``."""
    return f"{'ideal ' if record.get('ideal_wheels', is_ideal(record)) else ''}#{record['rank']}"
