"""Claiming an output and putting it in place: a results directory (:func:`output_directory`),
a file (:func:`output_file`, checked before the work by :func:`check_output_file`), a file
inside an output being written (:func:`atomic_file`), and what a command says it wrote."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import secrets
import shutil
import tempfile
from pathlib import Path

from ... import __version__
from .claims import CLAIM_LOCK, OutputError, busy_error, claim_dir, claim_file, is_held
from .manifest import (JOURNAL, MANIFEST, MANIFEST_FORMAT, digest, foreign_files, read_manifest, record,
                       relative_entries, remove_owned)


def _shown(names: list[str], limit: int = 3) -> str:
    more = f" and {len(names) - limit} more" if len(names) > limit else ""
    return ", ".join(names[:limit]) + more


def _check_replaceable_dir(out: Path, shown: str, option: str, force: bool) -> bool:
    """Whether ``out`` (an existing directory) will be replaced; raises if it may not be."""
    if not any(out.iterdir()):
        return False                       # an empty directory: use it
    manifest = read_manifest(out)
    if manifest is None:
        entries = sorted(p.name + ("/" if p.is_dir() else "") for p in out.iterdir())
        raise OutputError(f"{option} {shown}: exists and is not a ddmr results directory (it holds "
                          f"{_shown(entries)}); ddmr replaces only its own results: choose a new directory")
    if is_held(out):
        raise busy_error(option, shown)
    if not force:
        raise OutputError(f"{option} {shown}: holds earlier ddmr results ({manifest['kind']}); "
                          "use --force to replace them, or choose a new directory")
    if manifest["format"] != MANIFEST_FORMAT:
        raise OutputError(f"{option} {shown}: holds results of an older ddmr, whose {MANIFEST} lists no checksums, "
                          "so ddmr cannot tell its files from yours; remove it yourself, or choose a new directory")
    foreign = foreign_files(out, manifest)
    if foreign:
        raise OutputError(f"{option} {shown}: holds files ddmr did not write, or that changed since "
                          f"({_shown(foreign)}); move them out first, or choose a new directory")
    return True


def _check_parent(parent: Path, shown: str, option: str) -> None:
    """That ``parent`` can hold the output: an existing, writable directory (created if need be)."""
    probe = parent
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise OutputError(f"{option} {shown}: {probe} is a file, not a directory")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{option} {shown}: cannot create {parent}: {exc.strerror or exc}") from None
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{option} {shown}: cannot write in {parent}: permission denied")


def _resolve(path: Path | str, option: str) -> tuple[Path, str]:
    shown = str(path)
    if not shown or "\0" in shown:
        raise OutputError(f"{option}: not a path: {shown!r}")
    try:
        out = Path(os.path.realpath(path))      # a link given as the destination: where it points
    except (OSError, ValueError) as exc:
        raise OutputError(f"{option} {shown}: not a usable path ({exc})") from None
    if out == out.parent:
        raise OutputError(f"{option} {shown}: is the root of the file system; choose a new directory")
    return out, shown


@dataclasses.dataclass
class Target:
    """An output being written: write into ``tmp``; ``replaced`` is set once it is in place."""

    path: Path
    tmp: Path
    shown: str = ""              # the path as the user gave it
    replaced: bool = False
    kept: Path | None = None     # where files that appeared during a replacement were kept


def _write_manifest(claim: Path, kind: str) -> None:
    files, dirs = relative_entries(claim)
    entries = {}
    for rel in files:
        if rel in (CLAIM_LOCK, MANIFEST, JOURNAL):
            continue
        entry = digest(claim / rel)
        if entry is None:
            raise OutputError(f"{claim / rel}: not a regular file; ddmr writes only regular files")
        entries[rel] = list(entry)
    (claim / MANIFEST).write_text(json.dumps(dict(
        format=MANIFEST_FORMAT, ddmr_version=__version__, kind=kind, files=entries, dirs=dirs), indent=1) + "\n")


@contextlib.contextmanager
def output_directory(out: Path | str, *, kind: str, force: bool = False, option: str = "--out"):
    """Claim the results directory ``out`` and yield a :class:`Target` to write into.

    ``kind`` ("run", "reproduction", "sweep", ...) goes into the manifest, with every file
    written into ``target.tmp``, its size and sha256. Raises :class:`OutputError` before
    yielding if ``out`` may not be written (see :mod:`ddmr.analysis.outputs`). On any exception
    inside the block (Ctrl-C included) the temporary directory is removed and ``out`` is
    left as it was.
    """
    out, shown = _resolve(out, option)
    cwd = Path(os.path.realpath(os.getcwd()))
    if out == cwd or out in cwd.parents:
        raise OutputError(f"{option} {shown}: is the current directory or holds it; choose a new directory")
    if out.exists() and not out.is_dir():
        raise OutputError(f"{option} {shown}: exists and is not a directory")
    _check_parent(out.parent, shown, option)
    claim, fd = claim_dir(out, option, shown)
    target = Target(out, claim, shown)
    try:
        if out.is_dir():
            _check_replaceable_dir(out, shown, option, force)
        yield target
        _write_manifest(claim, kind)
        os.unlink(claim / CLAIM_LOCK)
        if out.is_dir() and any(out.iterdir()):
            _check_replaceable_dir(out, shown, option, force)   # again: it may have changed meanwhile
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
            os.rename(out, old)
            os.rename(claim, out)
            target.replaced = True
            target.kept = remove_owned(old)
        else:
            if out.is_dir():
                out.rmdir()
            os.rename(claim, out)
    except BaseException:
        shutil.rmtree(claim, ignore_errors=True)
        raise
    finally:
        os.close(fd)


def check_output_file(out: Path | str, *, force: bool = False, option: str = "--out",
                      inputs=()) -> tuple[Path, str]:
    """Raise :class:`OutputError` if ``out`` may not be written (see :func:`output_file`);
    returns its absolute path and the path as given. For a command to check before its work."""
    out, shown = _resolve(out, option)
    if out.is_dir():
        raise OutputError(f"{option} {shown}: is a directory; give a file name")
    for name in inputs:
        src = Path(name)
        same = src.exists() and out.exists() and os.path.samefile(src, out)
        if same or Path(os.path.abspath(src)) == out:
            raise OutputError(f"{option} {shown}: is also the input {name}; write to another file")
    if out.exists() and not force:
        raise OutputError(f"{option} {shown}: exists; use --force to replace it, or choose another name")
    _check_parent(out.parent, shown, option)
    return out, shown


@contextlib.contextmanager
def output_file(out: Path | str, *, force: bool = False, option: str = "--out", inputs=()):
    """Claim the output file ``out`` and yield a :class:`Target` whose ``tmp`` file to write
    (in place: ``tmp`` is the claim, so it must not be replaced by another file).

    Refused (:class:`OutputError`, before yielding) if ``out`` is a directory, is one of
    ``inputs`` (paths the command reads), exists without ``force``, or cannot be written.
    On success ``tmp`` replaces ``out`` atomically; on any exception it is removed.
    """
    out, shown = check_output_file(out, force=force, option=option, inputs=inputs)
    claim, fd = claim_file(out, option, shown)
    target = Target(out, claim, shown)
    try:
        yield target
        target.replaced = out.exists()
        if target.replaced and not force:    # it appeared while we worked
            raise OutputError(f"{option} {shown}: appeared while ddmr worked; nothing was replaced")
        os.replace(claim, out)
    except BaseException:
        Path(claim).unlink(missing_ok=True)
        raise
    finally:
        os.close(fd)


def atomic_file(path: Path | str, write, *, root: Path | str | None = None) -> None:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then rename it to ``path``.

    For files inside an output being written (a sweep's chunks and tables), where the
    directory is already the command's own. With ``root`` (the results directory ``path``
    is in), the temporary and the file are recorded in its journal, and no directory
    between ``root`` and ``path`` may be a symbolic link. On any exception ``path`` is
    left as it was.
    """
    path = Path(path)
    if root is not None:
        root = Path(root)
        rel = path.relative_to(root)
        for i in range(1, len(rel.parts)):
            sub = root.joinpath(*rel.parts[:i])
            if sub.is_symlink() or (sub.exists() and not sub.is_dir()):
                raise OutputError(f"{root}: {sub.relative_to(root)} is not a directory ddmr made (a link or a "
                                  "file); ddmr does not write through it")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.ddmr-{secrets.token_hex(4)}.partial")
    if root is not None:
        record(root, tmp.relative_to(root).as_posix(), partial=True)
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o644)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)
        if root is not None:
            record(root, rel.as_posix(), digest(tmp))
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def free_bytes(path: Path | str) -> int | None:
    """Free bytes on the file system where ``path`` is or would be created (``None``: unknown)."""
    probe = Path(os.path.abspath(path))
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    try:
        return shutil.disk_usage(probe).free
    except OSError:
        return None


def said(target: Target) -> str:
    """``"wrote PATH"`` or ``"replaced PATH"``, for the command's last line."""
    verb = "replaced" if target.replaced else "wrote"
    text = f"{verb} {target.shown or target.path}"
    if target.kept is not None:
        text += f" (files that appeared in the old one meanwhile are kept in {target.kept})"
    return text
