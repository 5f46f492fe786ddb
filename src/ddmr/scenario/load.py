"""Reading, overriding and validating scenario files, with one clear line per problem."""

from __future__ import annotations

import copy
import re
import tomllib
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from .model import TRAJECTORY_KINDS, Scenario


class ScenarioError(ValueError):
    """Every problem found in one scenario, each a line ``FILE: key.path: what (got value)``."""

    def __init__(self, problems: list[str]):
        # one line per problem, whatever a key or a file name holds
        self.problems = [p.replace("\r", "\\r").replace("\n", "\\n") for p in problems]
        super().__init__("\n".join(self.problems))


_BRANCH = re.compile(r"^(bool|int|float|str|none|list\[.*\]|tuple\[.*\]|literal\[.*\]|"
                     r"function-.*|tagged-union.*|constrained-.*|lax-or-strict.*|json-or-python.*)$")


def _loc(loc: tuple) -> tuple[str, bool]:
    """The key path of a pydantic location, and whether it went through a union's branch."""
    out, branched = "", False
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in TRAJECTORY_KINDS and out == "trajectory":
            continue                      # the discriminated union's tag, not a key
        elif _BRANCH.match(str(part)):
            branched = True               # e.g. output.figures: list[...] | bool
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)", branched


def _collapse_unions(errors: list[dict]) -> list[dict]:
    """One error per field for values that matched no branch of a union type."""
    out, seen = [], {}
    for err in errors:
        loc, branched = _loc(err["loc"])
        if not branched:
            out.append(err)
            continue
        field = re.sub(r"\[\d+\]$", "", loc)
        if field in seen:
            prev = seen[field]
            if len(loc) > len(_loc(prev["loc"])[0]):       # an element's error says more
                out[out.index(prev)] = err
                seen[field] = err
            elif len(loc) == len(_loc(prev["loc"])[0]) and err["msg"] not in prev["msg"]:
                prev["msg"] = prev["msg"] + " or " + err["msg"][0].lower() + err["msg"][1:]
            continue
        err = dict(err)
        seen[field] = err
        out.append(err)
    return out


def _describe(err: dict) -> str:
    kind, msg = err["type"], err["msg"]
    loc = _loc(err["loc"])[0]
    got = err.get("input")
    if kind == "extra_forbidden":
        return f"{loc}: unknown key (check its spelling; `ddmr schema` lists every key)"
    if kind == "union_tag_invalid":
        return f"{loc}.kind: unknown kind {err['ctx']['tag']!r}; expected one of {list(TRAJECTORY_KINDS)}"
    if kind == "union_tag_not_found":
        return f"{loc}.kind: missing; expected one of {list(TRAJECTORY_KINDS)}"
    if kind == "missing":
        return f"{loc}: required key missing"
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    head = loc.split(".")[0]
    # a model-level check names its own keys: don't prefix them with the section again
    text = msg if (loc == "(top level)" or msg.startswith(head + ".") or msg.startswith(head + ":")) else f"{loc}: {msg}"
    if got is not None and not isinstance(got, dict) and kind != "value_error":
        text += f" (got {got!r})"
    return text


def parse_override(text: str) -> tuple[list[str], Any]:
    """``key.path=value`` with a TOML value (``1.5``, ``"pid"``, ``[0, 1]``, ``true``);
    a bare word is taken as a string."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key or any(not p for p in key.split(".")):
        raise ScenarioError([f"--set {text!r}: expected key.path=value"])
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return key.split("."), value


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    """A copy of ``data`` with each ``key.path=value`` set (tables created as needed)."""
    data = copy.deepcopy(data)
    for text in overrides:
        path, value = parse_override(text)
        node = data
        for i, part in enumerate(path[:-1]):
            nxt = node.setdefault(part, {})
            if not isinstance(nxt, dict):
                raise ScenarioError([f"--set {text!r}: {'.'.join(path[:i + 1])} is not a table"])
            node = nxt
        node[path[-1]] = value
    return data


def _key_path(loc: tuple) -> list:
    """The location as keys and list indices of the document (union branch names dropped)."""
    out = []
    for part in loc:
        if isinstance(part, int) or not (_BRANCH.match(str(part)) or
                                         (part in TRAJECTORY_KINDS and out == ["trajectory"])):
            out.append(part)
    return out


def _without(data: dict, locs: list[tuple]) -> tuple[dict, bool]:
    """A copy of ``data`` without the entries the errors point at (so their defaults apply);
    where an entry is missing, its closest existing parent entry goes instead."""
    data = copy.deepcopy(data)
    removed = False
    for loc in locs:
        path = _key_path(loc)
        while path:
            node = data
            try:
                for part in path[:-1]:
                    node = node[part]
                if isinstance(node, dict) and path[-1] in node:
                    del node[path[-1]]
                    removed = True
                    break
                if isinstance(node, list) and isinstance(path[-1], int) and path[-1] < len(node):
                    node[path[-1]] = None       # keep the other indices; None fails again
                    break
            except (KeyError, IndexError, TypeError):
                pass
            path = path[:-1]
    return data, removed


def validate_data(data: Any, *, source: str = "<scenario>", base_dir: Path | str = ".") -> Scenario:
    """Validate a parsed document; ``ScenarioError`` lists every problem.

    After the first round of key errors, the offending keys are dropped (their defaults
    stand in) and the document is checked again, so that problems between keys and those
    only the built objects can see are reported too, not hidden behind the first ones.
    """
    return validate_and_build(data, source=source, base_dir=base_dir)[0]


def validate_and_build(data: Any, *, source: str = "<scenario>", base_dir: Path | str = "."):
    """:func:`validate_data` and the :class:`ddmr.scenario.RunSpec` its check built, as
    ``(scenario, spec)``: for callers that need both (a sweep), built once."""
    if not isinstance(data, dict):
        raise ScenarioError([f"{source}: a scenario must be a table of sections, got {type(data).__name__}"])
    from .build import build      # building catches what only the domain objects know
    problems: list[str] = []
    seen: set[str] = set()          # key paths already reported: their defaults stand in now
    doc = data
    for _ in range(4):
        try:
            scenario = Scenario.model_validate(doc, context={"base_dir": str(base_dir)})
        except ValidationError as exc:
            errors = [e for e in _collapse_unions(exc.errors())
                      if not any(_loc(e["loc"])[0] == p or _loc(e["loc"])[0].startswith((p + ".", p + "["))
                                 for p in seen)]
            seen |= {_loc(e["loc"])[0] for e in exc.errors()}
            problems += [f"{source}: {_describe(e)}" for e in errors]
            doc, removed = _without(doc, [e["loc"] for e in exc.errors()])
            if not removed:
                break
            continue
        try:
            spec = build(scenario)
        except ScenarioError as exc:
            problems += [f"{source}: {p}" for p in exc.problems]
        if not problems:
            return scenario, spec
        break
    raise ScenarioError(list(dict.fromkeys(problems)))


def read_toml(path: Path | str) -> dict:
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ScenarioError([f"{path}: no such file"]) from None
    except IsADirectoryError:
        raise ScenarioError([f"{path}: is a directory, not a scenario file"]) from None
    except UnicodeDecodeError:
        raise ScenarioError([f"{path}: not UTF-8 text"]) from None
    except OSError as exc:
        raise ScenarioError([f"{path}: cannot read: {exc.strerror or exc.__class__.__name__}"]) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError([f"{path}: TOML syntax error: {exc}"]) from None


def load_scenario(path: Path | str, overrides: list[str] | None = None) -> Scenario:
    """Read, override (``key.path=value``) and validate a scenario file."""
    path = Path(path)
    data = apply_overrides(read_toml(path), overrides or [])
    return validate_data(data, source=str(path), base_dir=path.parent)
