"""Validating a parsed scenario document: every problem found, one clear line each, from
pydantic's errors and from building the run."""

from __future__ import annotations

import copy
import re
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from .errors import ScenarioError
from .keys import related
from .model import TRAJECTORY_KINDS, Scenario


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


def _section_of(loc: tuple):
    """The model class of the table that holds the key at pydantic location ``loc`` (its
    last part), or None where the path leaves the declared models."""
    import typing

    from pydantic import BaseModel
    model = Scenario
    for part in loc[:-1]:
        if isinstance(part, int):
            continue                          # an entry of a list: the list's item model
        if part in TRAJECTORY_KINDS and loc[0] == "trajectory":
            from . import model as models
            model = next((m for m in (models.SineThenLineTrajectory, models.LineTrajectory, models.CircleTrajectory,
                                      models.FigureEightTrajectory, models.WaypointsTrajectory)
                          if m.model_fields["kind"].annotation == typing.Literal[part]), None)
            if model is None:
                return None
            continue
        field = model.model_fields.get(part) if isinstance(model, type) else None
        if field is None:
            return None
        found, todo = None, [field.annotation]
        while todo and found is None:           # the model inside Optional[...], list[...], unions
            t = todo.pop()
            if isinstance(t, type) and issubclass(t, BaseModel):
                found = t
            else:
                todo.extend(a for a in typing.get_args(t) if a is not None)
        if found is None:
            return None
        model = found
    return model


def _close_key(loc: tuple) -> str | None:
    """The key of the same table most like the unknown key at ``loc`` (difflib), or None."""
    import difflib
    model, key = _section_of(loc), loc[-1] if loc else None
    if model is None or not isinstance(key, str):
        return None
    near = difflib.get_close_matches(key, [k for k in model.model_fields if k != "kind"], n=1, cutoff=0.75)
    return near[0] if near else None


def describe_error(err: dict) -> str:
    kind, msg = err["type"], err["msg"]
    loc = _loc(err["loc"])[0]
    got = err.get("input")
    if kind == "extra_forbidden":
        near = _close_key(err["loc"])
        if near is not None:
            return f"{loc}: unknown key (check its spelling: did you mean {near!r}? `ddmr schema` lists every key)"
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


def _lines(errors: list[dict]) -> list[str]:
    """One line per problem: the required keys missing from one table are one problem."""
    out, missing = [], {}
    for err in errors:
        loc = _loc(err["loc"])[0]
        if err["type"] == "missing" and "." in loc:
            parent, key = loc.rsplit(".", 1)
            if parent not in missing:
                missing[parent] = []
                out.append(("missing", parent))
            missing[parent].append(key)
        else:
            out.append(("line", describe_error(err)))
    return [item if kind == "line" else f"{item}.{missing[item][0]}: required key missing"
            if len(missing[item]) == 1 else f"{item}: required keys missing: {', '.join(missing[item])}"
            for kind, item in out]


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


def validate_data(data: Any, *, source: str = "<scenario>", base_dir: Path | str = ".",
                  allow_code: bool = True) -> Scenario:
    """Validate a parsed document; ``ScenarioError`` lists every problem.

    After the first round of key errors, the offending keys are dropped (their defaults
    stand in) and the document is checked again, so that problems between keys and those
    only the built objects can see are reported too, not hidden behind the first ones.

    ``allow_code=False`` (reading results): a user's ``velocity_loop = "FILE.py:CLASS"`` is
    never imported; its section is checked as plain data and the scenario is not built.
    """
    return validate_and_build(data, source=source, base_dir=base_dir, allow_code=allow_code)[0]


def validate_and_build(data: Any, *, source: str = "<scenario>", base_dir: Path | str = ".",
                       allow_code: bool = True):
    """:func:`validate_data` and the :class:`ddmr.scenario.RunSpec` its check built, as
    ``(scenario, spec)``: for callers that need both (a sweep), built once (``spec`` is
    None where ``allow_code=False`` left a user's loop or tracking law unimported, and so unbuilt)."""
    if not isinstance(data, dict):
        raise ScenarioError([f"{source}: a scenario must be a table of sections, got {type(data).__name__}"])
    from .build import build      # building catches what only the domain objects know
    problems: list[str] = []
    seen: set[str] = set()          # key paths already reported: their defaults stand in now
    doc = data
    for _ in range(4):
        try:
            # a [trajectory] dropped for its own problems: the defaults' one stands in, unreported
            dropped = "trajectory" in data and "trajectory" not in doc
            scenario = Scenario.model_validate(doc, context={"base_dir": str(base_dir), "trajectory_dropped": dropped,
                                                      "allow_code": allow_code})
        except ValidationError as exc:
            # an error at, below or above a location already reported is the same problem again
            errors = [e for e in _collapse_unions(exc.errors())
                      if not any(related(_loc(e["loc"])[0], p) for p in seen)]
            seen |= {_loc(e["loc"])[0] for e in exc.errors()}
            problems += [f"{source}: {line}" for line in _lines(errors)]
            doc, removed = _without(doc, [e["loc"] for e in exc.errors()])
            if not removed:
                break
            continue
        if not allow_code and (":" in scenario.controller.velocity_loop or ":" in scenario.controller.tracking):
            if not problems:            # building would import the user's part: read as data only
                return scenario, None
            break
        try:
            spec = build(scenario)
        except ScenarioError as exc:
            problems += [f"{source}: {p}" for p in exc.problems]
        if not problems:
            return scenario, spec
        break
    raise ScenarioError(list(dict.fromkeys(problems)))
