"""A sweep directory's store: the fingerprint of what was swept (with the documents as
stored), the directory's state (:class:`SweepState`: its chunks, its lock) and its creation
(:func:`prepare`). The directory's layout: :mod:`ddmr.analysis.sweep_report`."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import tomllib
from pathlib import Path

import tomli_w

from ... import __version__
from ...sim.batch import METRIC_KEYS
from ...sweep.run import BuiltRuns
from ...sweep.spec import Column, Sweep, draw_columns, parse_sweep
from ..outputs import OutputError, digest, hold, is_held, output_directory, read_manifest

DEFAULT_CHUNK_SIZE = 256
FINGERPRINT = "fingerprint.json"
CHUNK_ARRAYS = (*METRIC_KEYS, "ok", "position_error_trace", "trace_t_s")     # the arrays of a chunk file


def chunk_label(loop: str) -> str:
    """The velocity loop's part of a chunk's file name: its name, or for a user's
    ``FILE.py:CLASS`` the class and a hash of the spec (no path separators or colons)."""
    if ":" not in loop:
        return loop
    return f"{loop.rpartition(':')[2]}-{hashlib.sha256(loop.encode()).hexdigest()[:8]}"


class SweepError(ValueError):
    """A sweep directory that cannot be used as asked; the message is one line."""


# ---------------------------------------------------------------------------- fingerprints

def canonical_json(doc) -> str:
    return json.dumps(doc, sort_keys=True, separators=(",", ":"), ensure_ascii=True)


def file_sha256(data: bytes | str) -> str:
    return hashlib.sha256(data.encode() if isinstance(data, str) else data).hexdigest()


def fingerprint(sweep_doc: dict, base_doc: dict) -> str:
    """sha256 of the sweep (without its ``scenario`` file name), the resolved base and the
    ddmr version: what the numbers of a chunk depend on (with :func:`loop_files`)."""
    sweep_doc = {k: v for k, v in sweep_doc.items() if k != "scenario"}
    return file_sha256(canonical_json({"sweep": sweep_doc, "base": base_doc, "ddmr": __version__}))


def loop_files(sweep_doc: dict, base_doc: dict) -> dict[str, str]:
    """``{file: sha256}`` of the users' velocity-loop files the sweep runs (absolute paths;
    ``"missing"`` for a file that is gone): an edit to one changes the sweep's numbers."""
    return loop_file_digests(list(sweep_doc.get("controllers", []))
                             + [base_doc.get("controller", {}).get("velocity_loop", "")])


def loop_file_digests(specs) -> dict[str, str]:
    """``{file: sha256}`` of the files of the users' ``FILE.py:CLASS`` among ``specs`` (the
    files absolute; ``"missing"`` for one that is gone, or is a FIFO or a device: never read)."""
    out = {}
    for spec in specs:
        if ":" in spec:
            file = spec.rpartition(":")[0]
            entry = digest(file, follow=True)
            out[file] = entry[1] if entry is not None else "missing"
    return out


def _roundtrip(doc: dict) -> dict:
    """``doc`` as it reads back from the TOML ddmr writes for it."""
    return tomllib.loads(tomli_w.dumps(doc))


def stored_documents(sweep: Sweep, resolved: dict) -> tuple[dict, dict]:
    """The documents a sweep directory stores: ``sweep.toml`` (its ``scenario`` pointing at
    ``base_scenario.toml``) and the resolved base, exactly as they read back."""
    return (_roundtrip({**sweep.model_dump(mode="json", exclude_none=True), "scenario": "base_scenario.toml"}),
            _roundtrip(resolved))


# ---------------------------------------------------------------------------- state

@dataclasses.dataclass
class SweepState:
    """A sweep directory, checked: what it sweeps, and the chunks already done."""

    directory: Path
    shown: str                      # the directory as the user gave it
    sweep: Sweep
    resolved: dict                  # the resolved base scenario
    fingerprint: str
    chunk_size: int
    done: set = dataclasses.field(default_factory=set)       # {(loop, start)} verified chunks
    paths: dict = dataclasses.field(default_factory=dict)    # {(loop, start): its chunk file}
    notes: list = dataclasses.field(default_factory=list)    # what the check did, one line each
    lock_fd: int | None = None
    _columns: dict | None = None
    built: BuiltRuns | None = None  # the runs the draws' check built, for :func:`compute` to simulate

    @property
    def columns(self) -> dict[str, Column]:
        if self._columns is None:
            self._columns = draw_columns(self.sweep)
        return self._columns

    @property
    def n(self) -> int:
        return self.sweep.draws

    def chunks(self) -> list[tuple[str, int, int]]:
        """Every chunk of the sweep, as (loop, start, stop)."""
        return [(loop, s, min(self.n, s + self.chunk_size)) for loop in self.sweep.controllers
                for s in range(0, self.n, self.chunk_size)]

    def todo(self) -> list[tuple[str, int, int]]:
        return [c for c in self.chunks() if c[:2] not in self.done]

    def counts(self) -> tuple[int, int]:
        """(all runs over all controllers, runs still to simulate)."""
        return self.n * len(self.sweep.controllers), sum(stop - start for _, start, stop in self.todo())

    def chunk_path(self, loop: str, start: int, stop: int, sha: str) -> Path:
        return self.directory / "chunks" / f"{chunk_label(loop)}_{start:010d}-{stop:010d}.{sha}.npz"

    def close(self) -> None:
        if self.lock_fd is not None:
            os.close(self.lock_fd)
            self.lock_fd = None


def take_lock(directory: Path, shown: str, option: str) -> int:
    try:
        return hold(directory, option, shown)
    except OutputError:
        raise SweepError(f"{option} {shown}: another ddmr command is writing in it now (a sweep running?); "
                         "wait for it to finish") from None


def check_new_out(out: Path | str, *, force: bool) -> None:
    """Refuse ``--out`` naming an earlier sweep without ``force`` (naming ``--resume`` and
    ``--force``), or one a sweep is running in; anything else is :func:`output_directory`'s."""
    path = Path(out)
    manifest = read_manifest(path) if path.is_dir() else None
    if manifest is None or manifest.get("kind") != "sweep":
        return
    if is_held(path):
        raise SweepError(f"--out {out}: another ddmr sweep is running in it now; wait for it to finish, "
                         "or choose a new directory")
    if not force:
        status = "complete" if (path / "metadata.json").exists() else "not finished"
        raise SweepError(f"--out {out}: holds an earlier sweep ({status}); use --resume {out} to finish it, "
                         "or --force to replace it, or choose a new directory")


def prepare(directory: Path | str, sweep: Sweep, resolved: dict, *, chunk_size: int = DEFAULT_CHUNK_SIZE,
            force: bool = False, check=None, columns: dict | None = None):
    """Create the sweep directory with the resolved sweep, base and fingerprint, at once.

    ``check()`` runs once the directory is claimed and before anything is written (the
    draws' validation): if it raises, nothing is left. It may return the runs it built
    (:class:`~ddmr.sweep.run.BuiltRuns`): :func:`compute` then simulates those, if they
    were built from the base exactly as stored. Returns the :class:`SweepState`
    (holding the directory's lock; the sweep is read back as stored, so a new sweep and a
    resumed one compute from the same documents) and the :class:`~.outputs.Target`.
    ``columns``: the draws of ``sweep``, if they are made already.
    """
    sweep_doc, base_doc = stored_documents(sweep, resolved)
    fp = fingerprint(sweep_doc, base_doc)
    stored = parse_sweep(sweep_doc, source="sweep.toml")
    fd = built = None
    try:
        with output_directory(directory, kind="sweep", force=force) as target:
            if check is not None:
                built = check()
            tmp = target.tmp
            fd = take_lock(tmp, str(directory), "--out")
            (tmp / "chunks").mkdir()
            (tmp / "base_scenario.toml").write_text(tomli_w.dumps(base_doc))
            (tmp / "sweep.toml").write_text(tomli_w.dumps(sweep_doc))
            (tmp / FINGERPRINT).write_text(json.dumps(dict(
                format=1, ddmr_version=__version__, fingerprint=fp, chunk_size=chunk_size,
                loop_files=loop_files(sweep_doc, base_doc),
                draws=stored.draws, controllers=list(stored.controllers),
                sweep=sweep_doc, base=base_doc), indent=1) + "\n")
    except BaseException:
        if fd is not None:
            os.close(fd)
        raise
    if built is not None and (columns is None or canonical_json(built.base) != canonical_json(base_doc)):
        built = None                 # not built from these very documents: compute builds its own
    state = SweepState(Path(target.path), target.shown, stored, base_doc, fp, chunk_size, lock_fd=fd,
                       _columns=columns, built=built)
    return state, target
