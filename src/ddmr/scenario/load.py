"""Reading, overriding and validating scenario files, with one clear line per problem."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from .model import TRAJECTORY_KINDS, Scenario


class ScenarioError(ValueError):
    """Every problem found in one scenario, each a line ``FILE: key.path: what (got value)``."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


def _loc(loc: tuple) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in TRAJECTORY_KINDS and out == "trajectory":
            continue                      # the discriminated union's tag, not a key
        elif part in ("function-after", "tagged-union") or str(part).startswith(("function-", "list[", "tuple[")):
            continue
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


def _describe(err: dict) -> str:
    kind, msg = err["type"], err["msg"]
    loc = _loc(err["loc"])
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


def validate_data(data: Any, *, source: str = "<scenario>", base_dir: Path | str = ".") -> Scenario:
    """Validate a parsed document; ``ScenarioError`` lists every problem."""
    if not isinstance(data, dict):
        raise ScenarioError([f"{source}: a scenario must be a table of sections, got {type(data).__name__}"])
    try:
        scenario = Scenario.model_validate(data, context={"base_dir": str(base_dir)})
    except ValidationError as exc:
        raise ScenarioError([f"{source}: {_describe(e)}" for e in exc.errors()]) from None
    from .build import build      # building catches what only the domain objects know
    try:
        build(scenario)
    except ScenarioError as exc:
        raise ScenarioError([f"{source}: {p}" for p in exc.problems]) from None
    return scenario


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
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError([f"{path}: TOML syntax error: {exc}"]) from None


def load_scenario(path: Path | str, overrides: list[str] | None = None) -> Scenario:
    """Read, override (``key.path=value``) and validate a scenario file."""
    path = Path(path)
    data = apply_overrides(read_toml(path), overrides or [])
    return validate_data(data, source=str(path), base_dir=path.parent)
