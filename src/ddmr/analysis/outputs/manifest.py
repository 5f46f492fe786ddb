"""What ddmr wrote into a results directory: its manifest (``.ddmr.json``) and journal
(``.ddmr.journal``), read back and appended to, the checksums of its files, the entries
that are not its own, and the removal of what is."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from pathlib import Path

from ..._files import FileReadError, open_regular, read_limited

MANIFEST = ".ddmr.json"
JOURNAL = ".ddmr.journal"     # files written into a results directory after it was made
MANIFEST_FORMAT = 2           # 1 (before 2026-12): file names and glob patterns, no checksums
_MAX_MANIFEST_BYTES = 64 << 20


# ---------------------------------------------------------------------------- what ddmr wrote

def digest(path: Path | str, sizes=None, *, follow: bool = False) -> tuple[int, str] | None:
    """``(size, sha256)`` of the regular file ``path``, not followed through a link unless
    ``follow``; ``None`` for anything else (a link, a FIFO, a device, a directory, a missing
    file), or when ``sizes`` (a set of sizes) is given and the file's size is not among them."""
    try:
        fh = open_regular(path, follow=follow)
    except FileReadError:
        return None
    with fh:
        size = os.fstat(fh.fileno()).st_size
        if sizes is not None and size not in sizes:
            return None
        h = hashlib.sha256()
        size = 0
        while block := fh.read(1 << 20):
            h.update(block)
            size += len(block)
    return size, h.hexdigest()


def relative_entries(directory: Path) -> tuple[list[str], list[str]]:
    """(every non-directory entry, every directory) under ``directory``, symbolic links
    listed as entries and never followed, as sorted POSIX paths relative to it."""
    files, dirs = [], []
    for root, subdirs, names in os.walk(directory):
        rel = Path(root).relative_to(directory)
        files += [(rel / f).as_posix() for f in names]
        for d in subdirs:
            (files if (Path(root) / d).is_symlink() else dirs).append((rel / d).as_posix())
    return sorted(files), sorted(dirs)


def _rel_files(directory: Path) -> list[str]:
    return relative_entries(directory)[0]


def _read_small(path: Path) -> bytes | None:
    """The bytes of the regular file ``path`` (not through a link), at most 64 MiB; else None."""
    try:
        return read_limited(path, _MAX_MANIFEST_BYTES, follow=False)
    except FileReadError:
        return None


def _entry(value) -> tuple[int, str] | None:
    if (isinstance(value, list) and len(value) == 2 and isinstance(value[0], int) and not isinstance(value[0], bool)
            and isinstance(value[1], str) and len(value[1]) == 64):
        return value[0], value[1]
    return None


def read_manifest(directory: Path | str) -> dict | None:
    """The manifest of a ddmr results directory, or ``None`` if ``directory`` is not one.

    Returns ``{"kind", "format", "files", "dirs", "partial"}``: ``files`` maps each path ddmr
    wrote (relative, POSIX) to the set of ``(size, sha256)`` it wrote there (the journal
    may record several versions of one file), ``dirs`` the directories it made, ``partial``
    the temporaries it began. A manifest of format 1 (no checksums) gives no files.
    """
    directory = Path(directory)
    raw = _read_small(directory / MANIFEST)
    try:
        doc = json.loads(raw.decode("utf-8")) if raw is not None else None
    except (UnicodeDecodeError, ValueError, RecursionError):
        doc = None
    if not (isinstance(doc, dict) and isinstance(doc.get("kind"), str)):
        return None
    out = {"kind": doc["kind"], "format": doc.get("format", 1), "files": {}, "dirs": set(), "partial": set()}
    if out["format"] != MANIFEST_FORMAT:
        return out if isinstance(doc.get("files"), list) else None
    files, dirs = doc.get("files"), doc.get("dirs", [])
    if not (isinstance(files, dict) and isinstance(dirs, list) and all(isinstance(d, str) for d in dirs)):
        return None
    for rel, value in files.items():
        if (entry := _entry(value)) is None:
            return None
        out["files"].setdefault(rel, set()).add(entry)
    out["dirs"].update(dirs)
    _read_journal(directory, out)
    return out


def _read_journal(directory: Path, manifest: dict) -> None:
    try:
        fh = open_regular(directory / JOURNAL, follow=False)
    except FileReadError:
        return
    with fh:
        for line in fh:
            try:
                item = json.loads(line)
            except (UnicodeDecodeError, ValueError, RecursionError):
                continue                # a line cut short by a kill: what it named stays the user's
            if not (isinstance(item, dict) and isinstance(item.get("file"), str)):
                continue
            rel = item["file"]
            if item.get("partial") is True:
                manifest["partial"].add(rel)
            elif (entry := _entry([item.get("size"), item.get("sha256")])) is not None:
                manifest["files"].setdefault(rel, set()).add(entry)
                parts = rel.split("/")[:-1]
                manifest["dirs"].update("/".join(parts[:i + 1]) for i in range(len(parts)))


def foreign_files(directory: Path | str, manifest: dict) -> list[str]:
    """The entries under ``directory`` that are not, byte for byte, files ddmr wrote there
    (``manifest`` from :func:`read_manifest`): a user's file, an edited one, a link, a
    directory ddmr did not make (shown with a trailing ``/``)."""
    directory = Path(directory)
    files, dirs = relative_entries(directory)
    sizes = {}
    for rel, entries in manifest["files"].items():
        sizes[rel] = {size for size, _ in entries}
    foreign = []
    for rel in files:
        path = directory / rel
        if rel in (MANIFEST, JOURNAL) or rel in manifest["partial"]:
            if not path.is_symlink() and path.is_file():
                continue
        elif rel in sizes and digest(path, sizes[rel]) in manifest["files"][rel]:
            continue
        foreign.append(rel)
    for d in dirs:                      # a directory of the user's, named where nothing in it is
        if d not in manifest["dirs"] and not any(f.startswith(d + "/") for f in foreign):
            foreign.append(d + "/")
    return sorted(foreign)


def record(root: Path | str, rel: str, entry: tuple[int, str] | None = None, *, partial: bool = False) -> None:
    """Append to ``root``'s journal that ddmr wrote ``rel`` (its ``(size, sha256)``), or,
    with ``partial``, that it is beginning the temporary ``rel``."""
    item = {"file": rel, "partial": True} if partial else {"file": rel, "size": entry[0], "sha256": entry[1]}
    fd = os.open(Path(root) / JOURNAL, os.O_WRONLY | os.O_APPEND | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o644)
    try:
        os.write(fd, (json.dumps(item, separators=(",", ":")) + "\n").encode())
    finally:
        os.close(fd)


def record_file(root: Path | str, rel: str) -> None:
    """Record the file ``root/rel`` as it is now (one a library wrote in place, e.g. SQLite)."""
    entry = digest(Path(root) / rel)
    if entry is not None:
        record(root, rel, entry)


def remove_owned(directory: Path | str) -> Path | None:
    """Remove what ddmr wrote in ``directory`` (files still byte for byte as written, the
    directories it made once empty); returns ``directory`` if anything else is left."""
    return _remove_owned(Path(directory))


def _remove_owned(old: Path) -> Path | None:
    """Remove the manifest's files of a replaced directory; returns it if anything else is left."""
    manifest = read_manifest(old) or {"files": {}, "dirs": set(), "partial": set()}
    keep = set(foreign_files(old, manifest))
    for f in _rel_files(old):
        if f not in keep and f not in (MANIFEST, JOURNAL):
            (old / f).unlink(missing_ok=True)
    if not keep:
        for f in (JOURNAL, MANIFEST):
            (old / f).unlink(missing_ok=True)
    for d in sorted(manifest["dirs"], key=lambda d: -d.count("/")):
        with contextlib.suppress(OSError):
            (old / d).rmdir()
    with contextlib.suppress(OSError):
        old.rmdir()
        return None
    return old
