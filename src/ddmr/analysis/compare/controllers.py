"""The combinations of a ``--controllers`` value: ``TRACKING+LOOP``, the names they take, and
the ``--set`` overrides that make a scenario run one."""

from __future__ import annotations

import json


class CompareError(ValueError):
    """Bad input to ``ddmr compare``; each line of the message is one problem."""


def tracking_names() -> list[str]:
    """The tracking laws a combination may name (:data:`ddmr.control.protocol.TRACKING_REGISTRY`)."""
    from ...control.protocol import TRACKING_REGISTRY
    return list(TRACKING_REGISTRY)


def loop_names() -> list[str]:
    """ddmr's own velocity loops, in registration order (a user's is named ``FILE.py:CLASS``)."""
    from ...control.protocol import REGISTRY
    return [name for name, cls in REGISTRY.items() if getattr(cls, "builtin", False)]


_FORM = "give TRACKING+LOOP[,TRACKING+LOOP...] (e.g. kbbc+pid,kbbc+smc) or all"


def combinations(spec: str) -> list[tuple[str, str]]:
    """``(tracking, loop)`` of each combination of a ``--controllers`` value: a comma-separated
    list of ``TRACKING+LOOP``, or ``all`` (every tracking law a scenario can select x every
    velocity loop).

    >>> combinations("kbbc+pid, kbbc+smc")
    [('kbbc', 'pid'), ('kbbc', 'smc')]

    :class:`CompareError` (one line) for an empty or malformed entry, an unknown name or an
    entry listed twice."""
    tracks, loops = tracking_names(), loop_names()
    text = spec.strip()
    if text == "all":
        return [(t, lp) for t in tracks for lp in loops]
    out: list[tuple[str, str]] = []
    for raw in text.split(","):
        item = raw.strip()
        if not item:
            raise CompareError(f"--controllers: empty entry in {spec!r}; {_FORM}")
        if item == "all":
            raise CompareError(f"--controllers: 'all' is every combination: give it alone, not in {spec!r}")
        track, plus, loop = (part.strip() for part in item.partition("+"))
        if not plus or not track or not loop or "+" in loop:
            raise CompareError(f"--controllers: {item!r} is not TRACKING+LOOP; {_FORM}")
        if track not in tracks and ":" not in track:
            raise CompareError(f"--controllers: unknown tracking law {track!r} in {item!r}; "
                               f"expected one of ({', '.join(tracks)}) or FILE.py:CLASS")
        if loop not in loops and ":" not in loop:
            raise CompareError(f"--controllers: unknown velocity loop {loop!r} in {item!r}; "
                               f"expected one of ({', '.join(loops)}) or FILE.py:CLASS")
        if (track, loop) in out:
            raise CompareError(f"--controllers: {item!r} is listed twice; each combination runs once")
        out.append((track, loop))
    return out


def combination_id(track: str, loop: str) -> str:
    return f"{track}+{loop}"


def combination_overrides(track: str, loop: str) -> list[str]:
    """The ``--set`` overrides that make a scenario run ``track + loop`` (the tracking law's
    first: a problem of the loop's names the loop). ``none`` (ideal velocity tracking) also
    sets ``actuator.kind = "velocity"``, the wheels it drives."""
    out = [f"controller.tracking={json.dumps(track)}", f"controller.velocity_loop={json.dumps(loop)}"]
    return out + ['actuator.kind="velocity"'] if loop == "none" else out
