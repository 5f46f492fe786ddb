"""The scenario key reference and JSON Schema, generated from the model so they cannot drift."""

from __future__ import annotations

import json
import types
import typing

from pydantic import BaseModel
from pydantic_core import PydanticUndefined

from .model import Scenario, TRAJECTORY_KINDS
from . import model as m

_TRAJECTORIES = {"sine_then_line": m.SineThenLineTrajectory, "line": m.LineTrajectory,
                 "circle": m.CircleTrajectory, "figure_eight": m.FigureEightTrajectory,
                 "waypoints": m.WaypointsTrajectory}


def json_schema() -> str:
    return json.dumps(Scenario.model_json_schema(), indent=2)


def _bounds(metadata) -> str:
    """`` > 0``, `` 1 to 10000``, `` >= 0`` ... of a number's constraints (annotated-types)."""
    got = {}
    for item in metadata:
        for inner in [item, *getattr(item, "metadata", [])]:      # a Field(...) inside Annotated
            for key in ("gt", "ge", "lt", "le"):
                if getattr(inner, key, None) is not None:
                    got[key] = getattr(inner, key)
    got = {k: (str(v) if isinstance(v, int) else f"{v:g}") for k, v in got.items()}
    low = (">", got["gt"]) if "gt" in got else (">=", got["ge"]) if "ge" in got else None
    high = ("<", got["lt"]) if "lt" in got else ("<=", got["le"]) if "le" in got else None
    if low and high and low[0] == ">=" and high[0] == "<=":
        return f" {low[1]} to {high[1]}"
    return "".join(f" {op} {v}" if i == 0 else f", {op} {v}" for i, (op, v) in enumerate(b for b in (low, high) if b))


def type_name(annotation, metadata=()) -> str:
    """The type of a key in words: ``float > 0``, ``int 1 to 10000 or "auto"``, ``float or
    unset``, the strings of a Literal."""
    args = typing.get_args(annotation)
    if typing.get_origin(annotation) in (typing.Union, types.UnionType) and (any(
            typing.get_origin(a) is typing.Annotated for a in args) or (  # or a tuple or "path"
            any(typing.get_origin(a) is tuple for a in args) and any(typing.get_origin(a) is typing.Literal
                                                                       for a in args))):
        parts = []
        for a in args:
            if a is type(None):
                parts.append("unset")
            elif typing.get_origin(a) is typing.Annotated:
                parts.append(type_name(typing.get_args(a)[0], a.__metadata__))
            else:
                parts.append(type_name(a))
        return " or ".join(parts)
    if annotation in (float, int):
        return annotation.__name__ + _bounds(metadata)
    text = repr(annotation).replace("typing.", "")
    for a, b in (("<class '", ""), ("'>", ""), ("NoneType", "none"), ("Annotated[", "")):
        text = text.replace(a, b)
    if "Literal" in text:
        args = [a for a in typing.get_args(annotation)] or []
        lits = [x for a in ([annotation] + list(args)) for x in typing.get_args(a) if isinstance(x, str)]
        if lits:
            return " or ".join(f'"{x}"' for x in dict.fromkeys(lits))
    if text.startswith(("Optional[", "Union[")):
        text = text.split("[", 1)[1] + ", none"
    for base in ("float", "int", "bool", "str", "list", "tuple"):
        if text.startswith(base):
            return base + (" or unset" if "none" in text else "")
    return text.split(",")[0].rstrip("]")


def default_text(field) -> str:
    if field.default is PydanticUndefined and field.default_factory is None:
        return "required"
    value = field.default if field.default_factory is None else field.default_factory()
    if isinstance(value, BaseModel):
        return "(table)"
    if value is None:
        return "unset"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(repr(v) for v in value) + "]"
    return repr(value)


def _sub_model(annotation):
    for cand in (annotation, *typing.get_args(annotation)):
        if isinstance(cand, type) and issubclass(cand, BaseModel):
            return cand
        for inner in typing.get_args(cand):
            if isinstance(inner, type) and issubclass(inner, BaseModel):
                return inner
    return None


def _section(model: type[BaseModel], prefix: str, out: list[str]) -> None:
    rows, subs = [], []
    for name, field in model.model_fields.items():
        sub = _sub_model(field.annotation)
        if sub is not None:
            subs.append((name, sub))
            continue
        rows.append(f"| `{name}` | {type_name(field.annotation, field.metadata)} | {default_text(field)} | "
                    f"{(field.description or '').replace('|', '/')} |")
    level = "##" if "." not in prefix.strip("[]") else "###"
    doc = (model.__doc__ or "").strip().splitlines()[0] if model.__doc__ else ""
    if rows:
        out += [f"{level} `[{prefix}]`", "", doc, "",
                "| key | type | default | meaning [unit] |", "|---|---|---|---|", *rows, ""]
    elif not subs and prefix.startswith("controller."):      # a loop without parameters (none)
        out += [f"{level} `[{prefix}]`", "", doc, "", "No keys.", ""]
    for name, sub in subs:
        table = f"{prefix}.{name}" if prefix else name
        if name == "payload":
            table = f"[{table}]"
        _section(sub, table, out)


def markdown() -> str:
    out = ["# Scenario files", "",
           "Generated from `ddmr.scenario.model` by `ddmr schema --markdown`; a test keeps this",
           "file equal to that output. Units are SI. Unknown keys are errors. `ddmr init` writes",
           "a commented example; `ddmr validate FILE` checks one; `ddmr run FILE` runs it.", ""]
    top = [n for n, f in Scenario.model_fields.items() if _sub_model(f.annotation) is None]
    out += ["### top level", "", "| key | type | default | meaning [unit] |", "|---|---|---|---|"]
    for n in top:
        f = Scenario.model_fields[n]
        out.append(f"| `{n}` | {type_name(f.annotation, f.metadata)} | {default_text(f)} | {f.description or ''} |")
    out.append("")
    for name, field in Scenario.model_fields.items():
        if name == "trajectory":
            out += ["## `[trajectory]`", "", f"`kind` selects one of: {', '.join(f'`{k}`' for k in TRAJECTORY_KINDS)}.",
                    "Default: `sine_then_line` with its defaults.", ""]
            for kind in TRAJECTORY_KINDS:
                sub: list[str] = []
                _section(_TRAJECTORIES[kind], "trajectory", sub)
                sub[0] = f"### `kind = \"{kind}\"`"
                out += sub
            continue
        sub_model = _sub_model(field.annotation)
        if sub_model is not None:
            _section(sub_model, name, out)
    return "\n".join(out).rstrip() + "\n"
