"""Parameters declared once: a dataclass field with its unit, bounds, symbol and
description, from which validation, the scenario sections and the docs are generated."""

from __future__ import annotations

import dataclasses
import functools
import math
import typing
from typing import Any


def param(default: Any = dataclasses.MISSING, *, unit: str = "-", symbol: str = "", description: str,
          gt: float | None = None, ge: float | None = None, lt: float | None = None, le: float | None = None,
          choices: tuple[str, ...] | None = None, log: bool = False, section: bool = True):
    """A parameter (of a controller, a robot, a motor): a dataclass field with its declaration.

    ``unit`` (SI, ``"-"`` if none), ``symbol`` (as in the docs), ``description``; bounds
    ``gt``/``ge``/``lt``/``le`` for numbers, ``choices`` for strings; ``log``: a tuner should search
    it on a log scale; ``section``: appears in the scenario section (default)."""
    meta = dict(unit=unit, symbol=symbol, description=description, gt=gt, ge=ge, lt=lt, le=le,
                choices=choices, log=log, section=section)
    return dataclasses.field(default=default, metadata={"ddmr": meta})


def declarations(cls) -> dict[str, dict]:
    """``{field: declaration}`` of a class's :func:`param` fields, in order, each with its
    ``default`` and its ``type`` (the resolved annotation). (Resolved once per class: every
    parameter object checks its fields with them.)"""
    return {name: dict(d) for name, d in _declarations(cls).items()}


@functools.cache
def _declarations(cls) -> dict[str, dict]:
    hints = typing.get_type_hints(cls)
    return {f.name: dict(f.metadata["ddmr"], default=f.default, type=hints[f.name])
            for f in dataclasses.fields(cls) if "ddmr" in f.metadata}


def check_params(obj, *, qualified: bool = False) -> None:
    """``ValueError``/``TypeError`` naming the field and the value for each declared bound
    (the field as ``Class.field`` if ``qualified``)."""
    for name, d in _declarations(type(obj)).items():       # (read only: no copies)
        value = getattr(obj, name)
        label = f"{type(obj).__name__}.{name}" if qualified else f"`{name}`"
        if d["choices"] is not None:
            if value not in d["choices"]:
                raise ValueError(f"{label} must be one of {d['choices']}, got {value!r}.")
            continue
        if isinstance(value, bool) and type(d["default"]) is bool:
            continue
        if value is None and d["default"] is None:
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise TypeError(f"{label} must be a number [{d['unit']}], got {value!r}.")
        gt, ge, lt, le = d["gt"], d["ge"], d["lt"], d["le"]
        if (math.isfinite(value) and (gt is None or value > gt) and (ge is None or value >= ge)
                and (lt is None or value < lt) and (le is None or value <= le)):
            continue                                         # (the common case, without the message)
        rules = [("finite", math.isfinite(value))]
        for key, text, ok in (("gt", ">", lambda b: value > b), ("ge", ">=", lambda b: value >= b),
                              ("lt", "<", lambda b: value < b), ("le", "<=", lambda b: value <= b)):
            if d[key] is not None:
                rules.append((f"{text} {d[key]:g}", ok(d[key])))
        if not all(ok for _, ok in rules):
            raise ValueError(f"{label} must be {' and '.join(r for r, _ in rules)} [{d['unit']}], "
                             f"got {value!r}.")
