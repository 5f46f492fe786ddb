"""The search space of ``ddmr tune``: the gains a study tunes (:class:`Knob`), their ranges,
what it leaves as the scenario gives it; and :class:`TuneError`."""

from __future__ import annotations

import dataclasses
import math

RANGE_FACTOR = 30.0                # default search range: value / 30 .. value * 30


class TuneError(ValueError):
    """A bad request to ``ddmr tune``, one line."""


@dataclasses.dataclass(frozen=True)
class Knob:
    """One tuned gain: its section key, search bounds and scale."""

    key: str
    low: float
    high: float
    log: bool
    start: float


def _numeric(scenario) -> tuple[dict[str, dict], dict[str, float]]:
    """The numeric keys of the loop's section, ``{key: declaration}`` and ``{key: value}``;
    a sub-table the scenario gives (``[controller.pid.angular]``) as ``angular.kp``, ..."""
    from ..._params import declarations
    cls = scenario.controller.loop_class          # (a user's FILE.py:CLASS too, as the scenario resolves it)
    decl = cls.section_declarations() if hasattr(cls, "section_declarations") else declarations(cls)
    section = scenario.controller.loop_section().model_dump()

    def number(v):
        return isinstance(v, (int, float)) and not isinstance(v, bool)
    numeric, values = {}, {}
    for k, d in decl.items():
        if not d.get("section", True) or d.get("choices") is not None:
            continue
        if d["type"] in (float, int) and number(section.get(k)):
            numeric[k], values[k] = d, float(section[k])
        elif isinstance(section.get(k), dict) and dataclasses.is_dataclass(d["type"]):
            sub = declarations(d["type"])
            for j, dj in sub.items():
                if dj.get("choices") is None and dj["type"] in (float, int) and number(section[k].get(j)):
                    numeric[f"{k}.{j}"], values[f"{k}.{j}"] = dj, float(section[k][j])
    return numeric, values


def period_bounded(scenario, key: str) -> bool:
    """Whether the loop's ``key`` is a filter time constant that a sampled loop needs at
    least one control period long (the rule ``ddmr run`` checks: the loop's
    ``sample_period_limit_s`` names it when it is the shortest)."""
    if scenario.simulation.mode != "sampled" or not key.endswith("_s") or "." in key:
        return False
    cls = scenario.controller.loop_class
    section = scenario.controller.loop_section().model_dump()
    probe = 1e-9 * float(scenario.simulation.control_period_s)
    try:
        loop = cls.from_section({**section, key: probe}) if hasattr(cls, "from_section") else cls(**{**section, key: probe})
        _, field = loop.sample_period_limit_s(named=True)
    except (TypeError, ValueError, AttributeError):
        return False
    return field == key


def knobs(scenario, loop: str, ranges: dict[str, tuple[float, float]], only=None) -> list[Knob]:
    """The gains of ``loop`` to tune: ``only`` (names) or every ``log=True`` numeric one
    that is not 0 (a gain at 0 is off: it stays off unless named), those of a sub-table
    the scenario gives (``angular.kp``, ...) included; ranges from ``ranges`` or around the
    scenario's value (see :mod:`ddmr.analysis.tune`), a filter time constant from one control
    period up (:func:`period_bounded`)."""
    loop = scenario.controller.loop_class.name
    numeric, section = _numeric(scenario)
    names = list(only) if only else [k for k, d in numeric.items() if d.get("log") and section[k] != 0]
    for k in list(names) + list(ranges):
        if k not in numeric:
            raise TuneError(f"--params/--range: {k!r} is not a numeric gain of controller.{loop} "
                            f"(one of {', '.join(numeric) or 'none'})")
    names += [k for k in ranges if k not in names]
    if not names:
        raise TuneError(f"--loop {loop}: it declares no gain to tune; name some with --range KEY=LO:HI")
    period = float(scenario.simulation.control_period_s)
    out = []
    for k in names:
        d, value = numeric[k], float(section[k])
        log = bool(d.get("log"))
        if k in ranges:
            lo, hi = ranges[k]
        elif value > 0:
            lo, hi = value / RANGE_FACTOR, value * RANGE_FACTOR
        else:
            raise TuneError(f"controller.{loop}.{k} = {value:g}: no range around 0; give --range {k}=LO:HI")
        for b in ("gt", "ge"):
            if d.get(b) is not None:
                lo = max(lo, d[b] if b == "ge" else d[b] * (1 + 1e-9) if d[b] > 0 else 1e-12)
        if d.get("le") is not None:
            hi = min(hi, d["le"])
        if log and lo <= 0:
            lo = hi / RANGE_FACTOR ** 2
        if period_bounded(scenario, k):              # a sampled filter needs tau >= the control period
            if hi < period:
                raise TuneError(f"--range {k}={lo:g}:{hi:g}: a filter time constant of a sampled loop must be at "
                                f"least simulation.control_period_s = {period:g} s; give HI >= {period:g}")
            lo = max(lo, period)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise TuneError(f"--range {k}={lo:g}:{hi:g}: needs finite LO < HI within its bounds")
        out.append(Knob(k, float(lo), float(hi), log, min(max(value, lo), hi)))
    return out


def not_tuned(scenario, ks) -> list[str]:
    """What of the loop's section the study leaves as the scenario gives it, one line each:
    the gains at 0 (off), the other log-scale gains left out by ``--params``."""
    loop = scenario.controller.loop_class.name
    numeric, section = _numeric(scenario)
    tuned = {k.key for k in ks}
    out = []
    zero = [k for k, d in numeric.items() if d.get("log") and k not in tuned and section[k] == 0]
    if zero:
        out.append(f"controller.{loop}: {', '.join(f'{k} = 0' for k in zero)} not tuned: a gain at 0 is off and "
                   f"stays off; tune it with --range {zero[0]}=LO:HI")
    left = [k for k, d in numeric.items() if d.get("log") and k not in tuned and section[k] != 0]
    if left:
        out.append(f"controller.{loop}: {', '.join(f'{k} = {section[k]:g}' for k in left)} not tuned (not in "
                   "--params): kept as the scenario gives them")
    section_doc = scenario.controller.loop_section().model_dump()
    if "angular" in section_doc and section_doc["angular"] is None and loop == "pid":
        out.append(f"controller.{loop}: no [controller.{loop}.angular]: the tuned kp, ki, kd act on both channels")
    return out


def parse_ranges(items) -> dict[str, tuple[float, float]]:
    """``["kp=5:60", ...]`` -> ``{"kp": (5.0, 60.0)}``; :class:`TuneError` naming a bad one."""
    out = {}
    for item in items or ():
        key, _, span = item.partition("=")
        lo, _, hi = span.partition(":")
        try:
            lo_f, hi_f = float(lo), float(hi)
        except ValueError:
            raise TuneError(f"--range {item!r}: expected KEY=LO:HI, e.g. kp=5:60") from None
        if not (math.isfinite(lo_f) and math.isfinite(hi_f) and lo_f < hi_f):
            raise TuneError(f"--range {item!r}: needs finite LO < HI")
        out[key.strip()] = (lo_f, hi_f)
    return out
