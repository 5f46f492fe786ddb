"""Reading, overriding and validating scenario files, with one clear line per problem."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path
from typing import Any

from .errors import ScenarioError
from .keys import EXAMPLES, KeyPathError, format_key, parse_key, related, set_key
from .model import Scenario
# describe_error and validate_and_build: importable from here too, as before
from .validate import describe_error, validate_and_build, validate_data  # noqa: F401


def _override_label(text: str) -> str:
    return f"--set {text}" if text and text.strip() == text else f"--set {text!r}"


def parse_override(text: str) -> tuple[tuple, Any]:
    """``KEY=VALUE``: a key path (:mod:`ddmr.scenario.keys`, e.g. ``controller.pid.kp`` or
    ``disturbances.payload[0].mass_kg``) and a TOML value (``1.5``, ``"pid"``, ``[0, 1]``,
    ``true``); a bare word is taken as a string. Returns the parsed path and the value."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ScenarioError([f"{_override_label(text)}: expected KEY=VALUE ({EXAMPLES})"])
    try:
        parts = parse_key(key)
    except KeyPathError as exc:
        raise ScenarioError([f"{_override_label(text)}: {exc}"]) from None
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return parts, value


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    """A copy of ``data`` with each ``KEY=VALUE`` of ``overrides`` set, in order.

    The grammar and its rules are those of sweep keys (:mod:`ddmr.scenario.keys`): tables
    are created as needed; an index addresses an entry that exists, in the document or,
    for a list the document lacks, in the defaults (``simulation.initial_pose[2]=0.5``
    works without an ``initial_pose``); a ``[trajectory]`` that an override creates is the
    default trajectory (``kind = "sine_then_line"``) unless the override sets ``kind``.

    A problem an override causes (a wrong value or type, an unknown key) is raised here,
    labelled ``--set KEY=VALUE: ...``; the file's own problems are left to the validation.
    """
    if not overrides:
        return copy.deepcopy(data)
    defaults = Scenario().model_dump(mode="json", exclude_none=True)
    new = copy.deepcopy(data)
    keys = []
    for text in overrides:
        parts, value = parse_override(text)
        keys.append((format_key(parts), text))
        try:
            set_key(new, parts, value, defaults=defaults)
        except KeyPathError as exc:
            raise ScenarioError([f"{_override_label(text)}: {exc}"]) from None
    trajectory = new.get("trajectory")
    if (isinstance(trajectory, dict) and "kind" not in trajectory
            and not isinstance(data.get("trajectory"), dict)):
        trajectory["kind"] = defaults["trajectory"]["kind"]

    def problems(doc) -> list[str]:
        mark = "\0"
        try:
            # data only: a user's loop is imported once, by the validation of the whole file
            # (its FILE.py relative to the scenario file, which is not known here)
            validate_data(doc, source=mark, allow_code=False)
        except ScenarioError as exc:
            return [p[len(mark) + 2:] for p in exc.problems if p.startswith(mark + ": ")]
        return []

    before, caused = set(problems(data)), []
    for problem in problems(new):
        loc = problem.split(": ", 1)[0]
        # a waypoint file is found relative to the scenario file, which is not known here
        if problem in before or loc == "trajectory.file":
            continue
        texts = [text for key, text in keys if related(loc, key)]
        if texts:
            if loc.startswith("trajectory.") and "unknown key" in problem and isinstance(trajectory, dict):
                problem += f"; trajectory.kind is {trajectory.get('kind')!r}"
            caused.append(f"{_override_label(texts[-1])}: {problem}")
    if caused:
        raise ScenarioError(caused)
    return new


#: Input files larger than this are refused before they are read [bytes].
MAX_INPUT_BYTES = 16 * 2**20
#: Tables and arrays nested deeper than this are refused (a scenario needs 4).
MAX_NESTING = 32


def nesting_depth(node) -> int:
    """How deeply dicts and lists nest in a parsed document (a scalar is 0), without recursion."""
    depth, stack = 0, [(node, 1)]
    while stack:
        item, level = stack.pop()
        if isinstance(item, dict):
            item = list(item.values())
        if isinstance(item, list):
            depth = max(depth, level)
            if level <= MAX_NESTING:          # deeper than the limit: no need to look further
                stack.extend((v, level + 1) for v in item if isinstance(v, (dict, list)))
    return depth


def read_toml(path: Path | str) -> dict:
    """Parse a TOML file; ``ScenarioError`` (one line naming the file) for anything that is
    not a regular file (a FIFO, a device, a directory: refused unread) holding a UTF-8 TOML
    document of at most :data:`MAX_INPUT_BYTES` bytes nested at most :data:`MAX_NESTING` levels."""
    from .._files import FileReadError, read_limited
    path = Path(path)
    try:
        # a regular file only (a FIFO, /dev/zero or a directory is refused unread)
        raw = read_limited(path, MAX_INPUT_BYTES, "a scenario file")
        text = raw.decode("utf-8")
    except FileReadError as exc:
        reason = {"missing": "no such file",
                  "too-large": (f"{exc.size:,} bytes is larger than the limit for an input file "
                                f"({MAX_INPUT_BYTES:,} bytes)" if exc.size is not None else
                                f"larger than the limit for an input file ({MAX_INPUT_BYTES:,} bytes)"),
                  "os": exc.reason.replace("cannot read it:", "cannot read:")}.get(exc.kind, exc.reason)
        raise ScenarioError([f"{path}: {reason}"]) from None
    except UnicodeDecodeError as exc:
        raise ScenarioError([f"{path}: not UTF-8 text (byte {exc.start})"]) from None
    try:
        data = tomllib.loads(text.removeprefix("\ufeff"))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError([f"{path}: TOML syntax error: {exc}"]) from None
    except RecursionError:
        data = None
    if data is None or nesting_depth(data) > MAX_NESTING:
        raise ScenarioError([f"{path}: tables or arrays nested more than {MAX_NESTING} levels deep; "
                             "a scenario or sweep file needs far fewer"])
    return data


def load_scenario(path: Path | str, overrides: list[str] | None = None) -> Scenario:
    """Read, override (``key.path=value``) and validate a scenario file.

    A problem the file does not have by itself is the overrides' doing, even at another
    key (a cross-field check, the keys of a ``trajectory.kind`` set, a waypoint file): it
    is labelled with the override after which it first appears, ``--set KEY=VALUE: ...``."""
    path = Path(path)
    raw = read_toml(path)
    data = apply_overrides(raw, overrides or [])
    try:
        return validate_data(data, source=str(path), base_dir=path.parent)
    except ScenarioError as exc:
        if not overrides or _names_user_code(raw) or _names_user_code(data):
            raise       # validating again would import the user's code again: its file labels its problems
        raise ScenarioError(_label_overrides(raw, list(overrides), exc.problems, path)) from None


def _names_user_code(doc) -> bool:
    """Whether a scenario document names a user's loop or tracking law (``velocity_loop`` or
    ``tracking = "FILE.py:CLASS"``)."""
    controller = doc.get("controller") if isinstance(doc, dict) else None
    if not isinstance(controller, dict):
        return False
    return any(isinstance(controller.get(k), str) and ":" in controller[k] for k in ("velocity_loop", "tracking"))


def _label_overrides(raw: dict, overrides: list[str], problems: list[str], path: Path) -> list[str]:
    """``problems`` (of ``raw`` with ``overrides``, each ``PATH: ...``), those the file does
    not have by itself labelled with the override that brought them about."""
    source = str(path)

    def found(doc) -> list[str]:
        try:
            validate_data(doc, source=source, base_dir=path.parent)
        except ScenarioError as exc:
            return exc.problems
        return []
    before, culprits, out = set(found(raw)), {}, []
    new = [p for p in problems if p not in before and p.startswith(source + ": ")]
    for k in range(1, len(overrides) + 1):
        if len(culprits) == len(new):
            break
        try:
            shown = set(found(apply_overrides(raw, overrides[:k])))
        except ScenarioError:       # a prefix an override after it mends (velocity_loop before actuator.kind)
            continue
        for p in new:
            if p not in culprits and p in shown:
                culprits[p] = overrides[k - 1]
    for p in problems:
        if p not in new:
            out.append(p)
            continue
        problem = p[len(source) + 2:]
        kind = (apply_overrides(raw, overrides).get("trajectory") or {}).get("kind")
        if problem.startswith("trajectory.") and "unknown key" in problem and kind is not None:
            problem += f"; trajectory.kind is {kind!r}"
        out.append(f"{_override_label(culprits.get(p, overrides[-1]))}: {problem}")
    return out
