"""The documents of a results directory, read and checked as data only: ``scenario.toml``
(validated as a scenario file, a user's code never imported), ``metadata.json``,
``metrics.json`` and a reproduction's ``metrics.json``."""

from __future__ import annotations

import json
import math
from pathlib import Path

from ..._files import FileReadError, read_limited
from ...scenario.load import MAX_NESTING, nesting_depth, read_toml
from ...sim.signals import MAX_SAMPLES
from .data import MAX_DOCUMENT_BYTES, ResultsError, file_problem, shown_value


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _read_text(path: Path, what: str) -> str:
    """The UTF-8 text of ``path`` (a leading BOM dropped), at most :data:`MAX_DOCUMENT_BYTES`;
    a regular file only (a FIFO, a device or a directory is refused unread)."""
    try:
        raw = read_limited(path, MAX_DOCUMENT_BYTES, what)
    except FileReadError as exc:
        if exc.kind == "missing":
            raise ResultsError(f"{path.parent}: not a results directory (no {path.name}); "
                               "give a directory written by `ddmr run` or `ddmr reproduce`") from None
        if exc.kind == "too-large":
            raise ResultsError(f"{path}: larger than {MAX_DOCUMENT_BYTES:,} bytes, the limit for {what}; "
                               "not a file ddmr wrote") from None
        raise ResultsError(file_problem(exc)) from None
    try:
        return raw.decode("utf-8").removeprefix("\ufeff")
    except UnicodeDecodeError as exc:
        raise ResultsError(f"{path}: cannot read it (not UTF-8 text: byte {exc.start})") from None


def read_json(path: Path) -> dict:
    text = _read_text(path, "a JSON file")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ResultsError(f"{path}: cannot read it (JSONDecodeError: {exc})") from None
    except RecursionError:
        deep = True
    else:
        deep = nesting_depth(data) > MAX_NESTING
    if deep:
        raise ResultsError(f"{path}: cannot read it (nested more than {MAX_NESTING} levels deep)")
    if not isinstance(data, dict):
        raise ResultsError(f"{path}: expected a JSON object, got {type(data).__name__}")
    return data


def read_scenario(path: Path) -> dict:
    """``scenario.toml``, validated as a scenario file and returned fully resolved, as data
    only: a user's ``velocity_loop = "FILE.py:CLASS"`` is never imported (its section is
    checked as plain data; what the report needs of it is in ``metadata.json``'s ``plugin``)."""
    from ...scenario import ScenarioError, validate_data
    if not path.exists():
        raise ResultsError(f"{path.parent}: not a results directory (no {path.name}); "
                           "give a directory written by `ddmr run` or `ddmr reproduce`")
    try:
        data = read_toml(path)
    except ScenarioError as exc:
        raise ResultsError(exc.problems[0]) from None
    try:
        scenario = validate_data(data, source=str(path), base_dir=path.parent, allow_code=False)
    except ScenarioError as exc:
        more = len(exc.problems) - 1
        raise ResultsError(exc.problems[0] + (f" (and {more} more problem{'s' * (more > 1)}: "
                                              f"`ddmr validate {path}` lists them)" if more else "")) from None
    except RecursionError:
        raise ResultsError(f"{path}: cannot read it (nested too deeply)") from None
    return scenario.model_dump(mode="json", exclude_none=True)


def check_meta(path: Path, meta: dict) -> None:
    """The keys of ``metadata.json`` that are read: status, reason, samples, t_end_s, diverged_at_s,
    warnings and assumptions (lists of strings)."""
    if "status" not in meta:
        raise ResultsError(f"{path}: status: missing (expected \"ok\" or \"diverged\")")
    if meta["status"] not in ("ok", "diverged"):
        raise ResultsError(f"{path}: status: expected \"ok\" or \"diverged\", got {shown_value(meta['status'])}")
    if meta.get("reason") is not None and not isinstance(meta["reason"], str):
        raise ResultsError(f"{path}: reason: expected a string or null, got {shown_value(meta['reason'])}")
    samples = meta.get("samples")
    if samples is not None and not (isinstance(samples, int) and not isinstance(samples, bool)
                                    and 1 <= samples <= MAX_SAMPLES + 1):
        raise ResultsError(f"{path}: samples: expected a whole number from 1 to {MAX_SAMPLES + 1:,}, "
                           f"got {shown_value(samples)}")
    for key in ("t_end_s", "diverged_at_s"):
        value = meta.get(key)
        if value is not None and not (_is_number(value) and math.isfinite(value) and value >= 0):
            raise ResultsError(f"{path}: {key}: expected a finite number >= 0 [s], got {shown_value(value)}")
    for key in ("warnings", "assumptions"):
        value = meta.get(key, [])
        if not (isinstance(value, list) and all(isinstance(w, str) for w in value)):
            raise ResultsError(f"{path}: {key}: expected a list of strings, got {shown_value(value)}")


def check_metrics(path: Path, metrics: dict) -> None:
    """A run's ``metrics.json``: every value a number or null, ``status`` a string."""
    for key, value in metrics.items():
        if key == "status":
            if not isinstance(value, str):
                raise ResultsError(f"{path}: status: expected a string, got {shown_value(value)}")
        elif value is not None and not _is_number(value):
            raise ResultsError(f"{path}: {shown_value(key)[1:-1]}: expected a number or null, got {shown_value(value)}")


def check_study(path: Path, doc: dict) -> None:
    """The keys of a reproduction's ``metrics.json`` that the report reads."""
    def fail(key, expected, value):
        raise ResultsError(f"{path}: {key}: expected {expected}, got {shown_value(value)}")
    claims = doc.get("claims", [])
    if not isinstance(claims, list):
        fail("claims", "a list", claims)
    for i, c in enumerate(claims):
        if not isinstance(c, dict):
            fail(f"claims[{i}]", "an object", c)
        for key, kind, name in (("claim", str, "a string"), ("evidence", str, "a string"),
                                ("holds", bool, "true or false")):
            if not isinstance(c.get(key), kind):
                fail(f"claims[{i}].{key}", name, c.get(key))
    runs = doc.get("runs", [])
    if not isinstance(runs, list):
        fail("runs", "a list", runs)
    for i, r in enumerate(runs):
        if not isinstance(r, dict):
            fail(f"runs[{i}]", "an object", r)
        for key in ("scenario", "controller"):
            if not isinstance(r.get(key), str):
                fail(f"runs[{i}].{key}", "a string", r.get(key))
    if "gains" in doc and not isinstance(doc["gains"], str):
        fail("gains", "a string", doc["gains"])
    setting = doc.get("setting", {})
    if not isinstance(setting, dict):
        fail("setting", "an object", setting)
    for key in ("label", "why"):
        if key in setting and not isinstance(setting[key], str):
            fail(f"setting.{key}", "a string", setting[key])
    assumptions = doc.get("assumptions", [])
    if not (isinstance(assumptions, list) and all(isinstance(a, str) for a in assumptions)):
        fail("assumptions", "a list of strings", assumptions)
