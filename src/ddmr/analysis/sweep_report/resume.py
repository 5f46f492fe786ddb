"""Resuming a sweep (``--resume``): :func:`open_sweep` trusts nothing it has not checked,
before any simulation: the stored files against the fingerprint, the chunk size, each
chunk's checksum and identity (see :mod:`ddmr.analysis.sweep_report`)."""

from __future__ import annotations

import io
import json
import os
import re
import tomllib
import zipfile
from pathlib import Path

import numpy as np

from ... import __version__
from ...sim.batch import METRIC_KEYS
from ...sweep.spec import parse_sweep
from ..outputs import read_manifest
from .store import (CHUNK_ARRAYS, FINGERPRINT, SweepError, SweepState, canonical_json, chunk_label, file_sha256,
                    fingerprint, loop_files, stored_documents, take_lock)

_CHUNK = re.compile(r"^([A-Za-z0-9_-]+)_([0-9]{10})-([0-9]{10})\.([0-9a-f]{64})\.npz$")


def _diff(old, new, path: str = "") -> list[str]:
    """``key old -> new`` for each value that differs between two documents."""
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for k in list(old) + [k for k in new if k not in old]:
            sub = f"{path}.{k}" if path else str(k)
            if '.' in str(k) or '[' in str(k):
                sub = f'{path}."{k}"' if path else f'"{k}"'
            if k not in new:
                out.append(f"{sub} removed (was {old[k]!r})")
            elif k not in old:
                out.append(f"{sub} added ({new[k]!r})")
            else:
                out += _diff(old[k], new[k], sub)
        return out
    if isinstance(old, list) and isinstance(new, list) and len(old) == len(new):
        return [d for i, (a, b) in enumerate(zip(old, new)) for d in _diff(a, b, f"{path}[{i}]")]
    if canonical_json(old) != canonical_json(new):
        def short(v):
            text = repr(v)
            return text if len(text) <= 40 else text[:37] + "..."
        return [f"{path or '(the whole file)'} {short(old)} -> {short(new)}"]
    return []


def _changes(old, new) -> str:
    diffs = _diff(old, new)
    return "; ".join(diffs[:3]) + (f"; and {len(diffs) - 3} more" if len(diffs) > 3 else "")


def _read_doc(path: Path, what: str, option: str, shown: str):
    from ..._files import FileReadError, read_limited
    from ...scenario.load import MAX_INPUT_BYTES
    try:
        return tomllib.loads(read_limited(path, MAX_INPUT_BYTES, what).decode("utf-8"))
    except FileReadError as exc:
        if exc.kind == "missing":
            raise SweepError(f"{option} {shown}: {what} is missing; it is what the sweep ran: restore it, or "
                             "start the sweep again (ddmr sweep SWEEP.toml --out NEW_DIR)") from None
        raise SweepError(f"{option} {shown}: {what} {exc.reason}; restore it, or start the sweep again") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, RecursionError) as exc:
        raise SweepError(f"{option} {shown}: {what} changed since the sweep started (it no longer reads: "
                         f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}); restore it, or "
                         "start the sweep again") from None


def open_sweep(directory: Path | str, *, chunk_size: int | None = None, sweep_file=None,
               option: str = "--resume") -> SweepState:
    """Check an existing sweep directory before resuming it; returns its state (locked).

    ``chunk_size``: refused unless it is the one the sweep started with (``None``: that
    one). ``sweep_file``: a sweep file given with ``--resume``, accepted only if it is the
    sweep of the directory (same draws and resolved base). Raises :class:`SweepError`
    (one line) for a directory that is not a sweep, is in use, or changed since it was
    started; damaged chunks are removed (to be recomputed) and said in ``state.notes``.
    """
    shown = str(directory)
    directory = Path(directory)
    if not directory.is_dir():
        what = "no such directory" if not directory.exists() else "not a directory"
        raise SweepError(f"{option} {shown}: not a sweep directory ({what})")
    manifest = read_manifest(directory)
    if manifest is None or manifest.get("kind") != "sweep":
        what = "not a ddmr results directory" if manifest is None else f"it holds ddmr {manifest['kind']} results"
        raise SweepError(f"{option} {shown}: not a sweep directory ({what})")
    fd = take_lock(directory, shown, option)
    try:
        state = _check(directory, shown, option, chunk_size, sweep_file)
    except BaseException:
        os.close(fd)
        raise
    state.lock_fd = fd
    return state


def _check(directory: Path, shown: str, option: str, chunk_size, sweep_file) -> SweepState:
    from ..._files import FileReadError, read_limited
    try:
        fpdoc = json.loads(read_limited(directory / FINGERPRINT, 1 << 30, FINGERPRINT).decode("utf-8"))
        ok = (isinstance(fpdoc, dict) and isinstance(fpdoc.get("sweep"), dict) and isinstance(fpdoc.get("base"), dict)
              and isinstance(fpdoc.get("chunk_size"), int) and fpdoc["chunk_size"] >= 1
              and isinstance(fpdoc.get("fingerprint"), str))
    except FileReadError as exc:
        if exc.kind != "missing":
            raise SweepError(f"{option} {shown}: {FINGERPRINT} {exc.reason}; start the sweep again") from None
        raise SweepError(f"{option} {shown}: {FINGERPRINT} is missing, so what the sweep ran cannot be checked "
                         "(a sweep started by an older ddmr?); start it again") from None
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        ok = False
    if not ok:
        raise SweepError(f"{option} {shown}: {FINGERPRINT} is damaged, so what the sweep ran cannot be checked; "
                         "start the sweep again")
    sweep_doc, base_doc = fpdoc["sweep"], fpdoc["base"]
    if fingerprint(sweep_doc, base_doc) != fpdoc["fingerprint"] and fpdoc.get("ddmr_version") == __version__:
        raise SweepError(f"{option} {shown}: {FINGERPRINT} is damaged (its content does not match its "
                         "fingerprint); start the sweep again")
    for file, sha in loop_files(sweep_doc, base_doc).items():
        if fpdoc.get("loop_files", {}).get(file) != sha:
            raise SweepError(f"{option} {shown}: the velocity loop {file} changed since the sweep started (or is "
                             "gone); restore it to finish this sweep, or start a new sweep with the change "
                             "(ddmr sweep SWEEP.toml --out NEW_DIR)")
    for name, stored in (("sweep.toml", sweep_doc), ("base_scenario.toml", base_doc)):
        now = _read_doc(directory / name, name, option, shown)
        if canonical_json(now) != canonical_json(stored):
            raise SweepError(f"{option} {shown}: {name} changed since the sweep started ({_changes(stored, now)}); "
                             "restore it to finish this sweep, or start a new sweep with the change "
                             "(ddmr sweep SWEEP.toml --out NEW_DIR)")
    if fpdoc.get("ddmr_version") != __version__:
        raise SweepError(f"{option} {shown}: the sweep was started by ddmr {fpdoc.get('ddmr_version')} and this is "
                         f"ddmr {__version__}; chunks of two versions may differ: finish it with ddmr "
                         f"{fpdoc.get('ddmr_version')}, or start it again")
    size = fpdoc["chunk_size"]
    if chunk_size is not None and chunk_size != size:
        raise SweepError(f"{option} {shown}: --chunk-size {chunk_size}, but the sweep was started with "
                         f"--chunk-size {size} (its chunks are runs 0-{size - 1}, {size}-...); leave "
                         "--chunk-size out to resume with it")
    try:
        sweep = parse_sweep(sweep_doc, source="sweep.toml")
    except Exception as exc:
        raise SweepError(f"{option} {shown}: sweep.toml: {str(exc).splitlines()[0]}") from None
    if sweep_file is not None:
        _same_sweep(sweep_file, sweep_doc, base_doc, option, shown)
    state = SweepState(directory, shown, sweep, base_doc, fpdoc["fingerprint"], size)
    _scan_chunks(state)
    return state


def _same_sweep(sweep_file, sweep_doc: dict, base_doc: dict, option: str, shown: str) -> None:
    from ...scenario.load import ScenarioError
    from ...sweep.run import resolve_base
    from ...sweep.spec import load_sweep
    path = Path(sweep_file)
    try:
        given, base = load_sweep(path)
        base_path = path.parent / given.scenario
        resolved = resolve_base(base, source=str(base_path), base_dir=base_path.parent)
    except ScenarioError as exc:
        raise SweepError(f"{exc.problems[0]} (and no SWEEP.toml is needed: `ddmr sweep {option} {shown}` "
                         "resumes the sweep stored there)") from None
    new_sweep, new_base = stored_documents(given, resolved)
    strip = lambda d: {k: v for k, v in d.items() if k != "scenario"}  # noqa: E731
    if canonical_json(strip(new_sweep)) != canonical_json(strip(sweep_doc)) or canonical_json(new_base) != canonical_json(base_doc):
        what = _changes(strip(sweep_doc), strip(new_sweep)) or f"its base scenario: {_changes(base_doc, new_base)}"
        raise SweepError(f"{path}: is not the sweep in {shown} ({what}); resume with `ddmr sweep {option} "
                         f"{shown}` alone, or start a new sweep with --out NEW_DIR")


def _loop_of(state: SweepState, label: str) -> str:
    """The controller of the sweep whose chunks are labelled ``label`` (the label itself if none)."""
    return next((c for c in state.sweep.controllers if chunk_label(c) == label), label)


def _verify_chunk(state: SweepState, path: Path, m: re.Match) -> str | None:
    """Why the chunk file ``path`` cannot be used (``None``: it is sound)."""
    loop, start, stop, sha = _loop_of(state, m.group(1)), int(m.group(2)), int(m.group(3)), m.group(4)
    if loop not in state.sweep.controllers or (start, stop) not in {(s, e) for _, s, e in state.chunks()}:
        return f"runs {start}-{stop - 1} of {loop} are not a chunk of this sweep"
    try:
        data = path.read_bytes()
    except OSError as exc:
        return f"cannot be read ({exc.strerror or exc})"
    if not data:
        return "empty"
    if file_sha256(data) != sha:
        return "its checksum does not match: changed or cut short since it was written"
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            arrays = {k: z[k] for k in (*CHUNK_ARRAYS, "fingerprint", "loop", "start", "stop")}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        return f"not a chunk file ({type(exc).__name__})"
    if str(arrays["fingerprint"]) != state.fingerprint:
        return "it belongs to another sweep"
    if (str(arrays["loop"]), int(arrays["start"]), int(arrays["stop"])) != (loop, start, stop):
        return (f"it holds runs {int(arrays['start'])}-{int(arrays['stop']) - 1} of {arrays['loop']}, "
                "not those its name says")
    if any(arrays[k].shape[:1] != (stop - start,) for k in (*METRIC_KEYS, "ok", "position_error_trace")):
        return "its arrays do not have one row per run"
    return None


def _scan_chunks(state: SweepState) -> None:
    """Verify the chunks on disk (:attr:`SweepState.done`, :attr:`SweepState.paths`); remove
    the temporaries of writes that were killed and the damaged chunks (files ddmr wrote under
    those names, changed since). Nothing is followed through a symbolic link, and a file
    ddmr did not write is left alone."""
    manifest = read_manifest(state.directory) or {"files": {}, "partial": set()}
    for name in ("chunks", "figures"):
        sub = state.directory / name
        if sub.is_symlink() or (sub.exists() and not sub.is_dir()):
            raise SweepError(f"--resume {state.shown}: {name}/ is not the directory ddmr made (a link or a file); "
                             "ddmr does not write through it: restore it, or start the sweep again")
    (state.directory / "chunks").mkdir(exist_ok=True)
    for rel in sorted(manifest["partial"]):
        path = state.directory / rel
        if path.is_file() and not path.is_symlink():
            path.unlink()
    for path in sorted((state.directory / "chunks").iterdir()):
        name = path.name
        rel = f"chunks/{name}"
        m = _CHUNK.match(name)
        if m is None or not path.is_file() or path.is_symlink() or rel not in manifest["files"]:
            if rel not in manifest["partial"]:
                state.notes.append(f"{state.shown}/chunks/{name}: not a chunk of this sweep; left alone and ignored")
            continue
        why = _verify_chunk(state, path, m)
        key = (_loop_of(state, m.group(1)), int(m.group(2)))
        if why is None and key not in state.done:
            state.done.add(key)
            state.paths[key] = path
            continue
        if why is None:
            why = "a second copy of a chunk"
        path.unlink()
        runs = int(m.group(3)) - int(m.group(2))
        state.notes.append(f"{state.shown}/chunks/{name}: damaged ({why}); removed, its {runs} runs are "
                           "simulated again")
