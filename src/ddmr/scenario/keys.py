"""Key paths: the one grammar of ``ddmr run --set KEY=VALUE`` and of a sweep's parameters.

A key path names one value of a scenario document: table keys joined by dots, each
optionally followed by list indices::

    robot.chassis_mass_kg
    disturbances.payload[0].mass_kg
    simulation.initial_pose[2]
    trajectory.points_m[1][0]

Keys are TOML bare keys without hyphens (letters, digits, ``_``; not starting with a
digit), indices are non-negative integers. :func:`parse_key` reads a path into its parts
(``("disturbances", "payload", 0, "mass_kg")``); :func:`set_key` sets one value in a
parsed document.

Tables along the path that the document lacks are created. A list index must address an
entry that exists: a list the document lacks is first taken from ``defaults`` (the same
place in the all-defaults scenario, so ``simulation.initial_pose[2]`` works on a file
without ``initial_pose``), but no list is ever lengthened by indexing past its end
(``disturbances.payload[1]`` needs two payloads in the document).
"""

from __future__ import annotations

import copy
import re
from typing import Any

_NAME = r"[A-Za-z_][A-Za-z0-9_]*"
_INDEX = r"\[[0-9]+\]"
_KEY = re.compile(rf"{_NAME}(?:{_INDEX})*(?:\.{_NAME}(?:{_INDEX})*)*")
_PART = re.compile(rf"({_NAME})|\[([0-9]+)\]")
EXAMPLES = "e.g. robot.chassis_mass_kg, disturbances.payload[0].time_s, simulation.initial_pose[2]"


class KeyPathError(ValueError):
    """A key path that is malformed or does not fit the document; the message is one line."""


def parse_key(text: Any) -> tuple[str | int, ...]:
    """The parts of key path ``text``: names (str) and list indices (int).

    >>> parse_key("disturbances.payload[0].mass_kg")
    ('disturbances', 'payload', 0, 'mass_kg')

    Raises
    ------
    KeyPathError
        If ``text`` is not a key path.
    """
    if not isinstance(text, str) or not _KEY.fullmatch(text):
        raise KeyPathError(f"not a key path: {text!r} ({EXAMPLES})")
    return tuple(name if name else int(index) for name, index in _PART.findall(text))


def format_key(parts) -> str:
    """The key path of ``parts``, the inverse of :func:`parse_key`.

    >>> format_key(("simulation", "initial_pose", 2))
    'simulation.initial_pose[2]'
    """
    out = ""
    for part in parts:
        out += f"[{part}]" if isinstance(part, int) else (("." if out else "") + part)
    return out


def related(a: str, b: str) -> bool:
    """Whether key path ``a`` is ``b``, or one of them lies inside the other.

    >>> related("disturbances.payload", "disturbances.payload[0].mass_kg"), related("robot", "robots")
    (True, False)
    """
    a, b = sorted((a, b), key=len)
    return a == b or b.startswith((a + ".", a + "["))


def _kind(node) -> str:
    return {dict: "table", list: "list", str: "string", bool: "boolean", int: "integer",
            float: "number"}.get(type(node), type(node).__name__)


def _child(node, part, missing=None):
    if isinstance(part, int):
        return node[part] if isinstance(node, list) and part < len(node) else missing
    return node.get(part, missing) if isinstance(node, dict) else missing


def set_key(doc: dict, parts, value, *, defaults: dict | None = None) -> None:
    """Set the value at key path ``parts`` of ``doc`` (in place) to ``value``.

    Missing tables are created. A list the document lacks is copied from the same place
    in ``defaults`` (if it has a list there); an index must be below the list's length.

    >>> doc = {}
    >>> set_key(doc, parse_key("simulation.initial_pose[2]"), 0.5,
    ...         defaults={"simulation": {"initial_pose": [0.0, 0.0, 0.0]}})
    >>> doc
    {'simulation': {'initial_pose': [0.0, 0.0, 0.5]}}

    Raises
    ------
    KeyPathError
        Naming the path where it does not fit the document: a value that is not a table
        where a key follows, not a list where an index follows, an index past the end.
    """
    parts = tuple(parts)
    node, default = doc, defaults
    for n, part in enumerate(parts):
        here = format_key(parts[:n])
        last = n == len(parts) - 1
        if isinstance(part, int):
            if not isinstance(node, list):
                raise KeyPathError(f"{format_key(parts)}: {here} is a {_kind(node)}, not a list, "
                                   f"so it has no entry [{part}]")
            if part >= len(node):
                held = ("it is empty" if not node else "it has 1 entry, [0]" if len(node) == 1
                        else f"it has {len(node)} entries, [0] to [{len(node) - 1}]")
                raise KeyPathError(f"{format_key(parts)}: {here} has no entry [{part}] ({held}); "
                                   "an index only addresses an entry that exists")
        elif not isinstance(node, dict):
            raise KeyPathError(f"{format_key(parts)}: {here} is a {_kind(node)}, not a table, "
                               f"so it has no key {part!r}")
        if last:
            node[part] = value
            return
        child, default = _child(node, part), _child(default, part)
        if child is None:
            nxt = parts[n + 1]
            if isinstance(nxt, int):
                if not isinstance(default, list):
                    raise KeyPathError(f"{format_key(parts)}: there is no list {format_key(parts[:n + 1])} "
                                       "to index; an index only addresses an entry that exists")
                child = copy.deepcopy(default)
            else:
                child = {}
            node[part] = child
        node = child
