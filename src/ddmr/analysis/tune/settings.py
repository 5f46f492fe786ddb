"""The settings of a ``ddmr tune`` study (``tune.json``): made and checked for a new study,
read back and checked for ``--resume``, with the fingerprints of what the study depends on."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path

from .space import TuneError, knobs
from .study import STUDY, Robust, make_sampler

SETTINGS = "tune.json"
MAX_HELD_OUT = 10_000_000          # held-out runs at most (a sweep's own limit of runs)


def _digest(path: Path) -> str:
    from ..outputs import digest
    entry = digest(path, follow=True)
    if entry is None:
        raise TuneError(f"{path}: not a regular file")
    return entry[1]


def dependencies(settings: dict, robust: "Robust") -> dict:
    """The fingerprints of what the study's numbers depend on beyond the scenario and sweep
    files (whose own :func:`new_settings` holds): the resolved base (the waypoints a file
    gives included) and a user's loop file."""
    from ..sweep_report import canonical_json, file_sha256, loop_file_digests
    return dict(resolved_sha256=file_sha256(canonical_json(robust.resolved)),
                loop_files=loop_file_digests([settings["loop"]]))


def new_settings(scenario_path, overrides, loop: str, sweep_path, *, objectives, sampler: str, seed: int,
                 ranges, params, penalty_saturation_m: float, penalty_chatter_m: float, held_out_runs: int | None):
    """The study's settings (what ``--resume`` continues), checked: the scenario with the
    loop, the sweep file, the gains and their ranges."""
    from ...scenario.load import load_scenario
    from ...sweep.spec import parse_sweep
    from ...scenario.load import read_toml
    scenario_path, sweep_path = Path(scenario_path).resolve(), Path(sweep_path).resolve()
    scenario = load_scenario(scenario_path, list(overrides) + [f'controller.velocity_loop="{loop}"'])
    sweep = parse_sweep(read_toml(sweep_path), source=str(sweep_path), sweep_dir=sweep_path.parent)
    if list(objectives) not in (["error"], ["error", "energy"]):
        raise TuneError(f"--objectives {','.join(objectives)}: expected error or error,energy")
    if sampler not in ("tpe", "cmaes"):
        raise TuneError(f"--sampler {sampler}: expected tpe or cmaes")
    make_sampler(sampler, len(objectives), int(seed))          # (cmaes needs its package)
    for name, w in (("--penalty-saturation", penalty_saturation_m), ("--penalty-chatter", penalty_chatter_m)):
        if not (math.isfinite(w) and w >= 0):
            raise TuneError(f"{name}: must be a finite length >= 0 [m], got {w!r}")
    ks = knobs(scenario, loop, ranges, params)
    if held_out_runs is not None and not (isinstance(held_out_runs, int) and 1 <= held_out_runs <= MAX_HELD_OUT):
        raise TuneError(f"--held-out: must be a whole number of runs from 1 to {MAX_HELD_OUT:,}, got {held_out_runs!r}")
    return dict(scenario=str(scenario_path), scenario_sha256=_digest(scenario_path), set=list(overrides),
                sweep=str(sweep_path), sweep_sha256=_digest(sweep_path), loop=loop, objectives=list(objectives),
                sampler=sampler, seed=int(seed), knobs=[dataclasses.asdict(k) for k in ks],
                penalty_saturation_m=float(penalty_saturation_m), penalty_chatter_m=float(penalty_chatter_m),
                held_out_runs=int(sweep.runs if held_out_runs is None else held_out_runs))


_SETTINGS_TYPES = dict(scenario=str, scenario_sha256=str, set=list, sweep=str, sweep_sha256=str, loop=str,
                       objectives=list, sampler=str, seed=int, knobs=list, penalty_saturation_m=(int, float),
                       penalty_chatter_m=(int, float), held_out_runs=int, trials=int, resolved_sha256=str,
                       loop_files=dict)


def _check_settings(doc, shown: str) -> dict:
    """``tune.json`` as ddmr wrote it, or :class:`TuneError` naming the first key that is not."""
    def bad(key, what, value):
        text = repr(value)
        text = text if len(text) <= 40 else text[:37] + "..."
        raise TuneError(f"--resume {shown}: {SETTINGS}: {key}: expected {what}, got {text}; the file is damaged: "
                        "start a new study in another directory")
    if not isinstance(doc, dict):
        bad("(the whole file)", "a JSON object", doc)
    for key, kind in _SETTINGS_TYPES.items():
        value = doc.get(key)
        if not isinstance(value, kind) or isinstance(value, bool):
            bad(key, f"{'a number' if kind == (int, float) else kind.__name__}", value)
    if doc["objectives"] not in (["error"], ["error", "energy"]):
        bad("objectives", '["error"] or ["error", "energy"]', doc["objectives"])
    if doc["sampler"] not in ("tpe", "cmaes"):
        bad("sampler", '"tpe" or "cmaes"', doc["sampler"])
    if not all(isinstance(o, str) for o in doc["set"]):
        bad("set", "a list of KEY=VALUE strings", doc["set"])
    for key in ("penalty_saturation_m", "penalty_chatter_m"):
        if not (math.isfinite(doc[key]) and doc[key] >= 0):
            bad(key, "a finite number >= 0", doc[key])
    if not 1 <= doc["held_out_runs"] <= MAX_HELD_OUT:
        bad("held_out_runs", f"a whole number from 1 to {MAX_HELD_OUT:,}", doc["held_out_runs"])
    if doc["trials"] < 1:
        bad("trials", "a whole number >= 1", doc["trials"])
    if not doc["knobs"]:
        bad("knobs", "at least one gain", doc["knobs"])
    for i, k in enumerate(doc["knobs"]):
        num = lambda v: isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)  # noqa: E731
        if not (isinstance(k, dict) and set(k) == {"key", "low", "high", "log", "start"} and isinstance(k["key"], str)
                and isinstance(k["log"], bool) and all(num(k[f]) for f in ("low", "high", "start"))):
            bad(f"knobs[{i}]", "{key, low, high, log, start}", k)
        if not (k["low"] < k["high"] and k["low"] <= k["start"] <= k["high"] and (k["low"] > 0 or not k["log"])):
            bad(f"knobs[{i}]", "low < high, start within them (low > 0 on a log scale)", k)
    return doc


def load_settings(directory: Path, shown: str | None = None) -> dict:
    """The settings of the study in ``directory``: ``tune.json`` checked against the
    directory's manifest (byte for byte as ddmr wrote it) and in every key, ``study.db`` an
    SQLite database, the scenario and sweep files unchanged (the rest of the study's
    dependencies: :func:`check_dependencies`)."""
    from ..._files import FileReadError, open_regular, read_limited
    from ...scenario.load import MAX_INPUT_BYTES
    from ..outputs import digest, read_manifest
    directory = Path(directory)
    shown = shown or str(directory)
    manifest = read_manifest(directory) if directory.is_dir() else None
    if manifest is None or manifest["kind"] != "tune":
        what = ("no such directory" if not directory.exists() else "it is not a directory" if not directory.is_dir()
                else "not a ddmr results directory"
                if manifest is None else f"it holds ddmr {manifest['kind']} results")
        raise TuneError(f"--resume {shown}: holds no ddmr tune study ({what})")
    path, study = directory / SETTINGS, directory / STUDY
    try:
        raw = read_limited(path, MAX_INPUT_BYTES, SETTINGS, follow=False)
    except FileReadError as exc:
        what = "missing or not a file" if exc.kind != "too-large" else f"larger than {MAX_INPUT_BYTES:,} bytes"
        raise TuneError(f"--resume {shown}: {SETTINGS} is {what}; start a new study in another directory") from None
    if (len(raw), hashlib.sha256(raw).hexdigest()) not in manifest["files"].get(SETTINGS, set()):
        raise TuneError(f"--resume {shown}: {SETTINGS} is not the file ddmr wrote (edited or damaged); start a new "
                        "study in another directory")
    try:
        doc = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise TuneError(f"--resume {shown}: {SETTINGS}: not JSON ({exc.__class__.__name__}); the file is damaged: "
                        "start a new study in another directory") from None
    settings = _check_settings(doc, shown)
    try:
        with open_regular(study, STUDY, follow=False) as fh:
            head = fh.read(16)
    except FileReadError:
        raise TuneError(f"--resume {shown}: {STUDY} is missing or not a file; the study cannot be continued: "
                        "start a new one") from None
    if head != b"SQLite format 3\x00":
        raise TuneError(f"--resume {shown}: {STUDY} is not an SQLite database; the study cannot be continued: "
                        "start a new one")
    for key, what in (("scenario", "the scenario"), ("sweep", "the sweep file")):
        p = Path(settings[key])
        entry = digest(p, follow=True)
        if entry is None:
            raise TuneError(f"--resume {shown}: {what} {p} is gone (or not a file)")
        if entry[1] != settings[f"{key}_sha256"]:
            raise TuneError(f"--resume {shown}: {what} {p} changed since the study began; a study continues "
                            "only on the same problem: start a new one in another directory")
    return settings


def check_dependencies(settings: dict, robust: Robust, shown: str) -> None:
    """Refuse to continue a study whose problem changed: a waypoint file the scenario names,
    or a user's velocity-loop file, edited since the study began."""
    now = dependencies(settings, robust)
    for file, sha in settings["loop_files"].items():
        if now["loop_files"].get(file) != sha:
            raise TuneError(f"--resume {shown}: the velocity loop {file} changed since the study began (or is "
                            "gone); restore it, or start a new study in another directory")
    if now["resolved_sha256"] != settings["resolved_sha256"]:
        raise TuneError(f"--resume {shown}: what the scenario {settings['scenario']} resolves to changed since the "
                        "study began (a file it names, such as its waypoints, was edited); restore it, or start a "
                        "new study in another directory")
