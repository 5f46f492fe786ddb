"""Writing outputs so that ddmr never loses a file it did not write.

Every command writes its output (a results directory or one file) under a hidden
temporary name beside its destination and renames it into place when complete, so an
interrupted command leaves nothing that looks finished. Around that:

- **Only its own files are ever removed.** A results directory holds a manifest,
  ``.ddmr.json``, listing every file ddmr wrote into it with its size and sha256; files
  a command writes into the directory later (a sweep's chunks, a study's database) are
  appended, with theirs, to its journal ``.ddmr.journal``. An existing ``--out`` that is
  not a ddmr results directory is refused; one that is is replaced only with
  ``force=True`` (``--force``), and only if every file under it is still, byte for byte,
  one that ddmr wrote there: a file the user added, edited, or linked in (nothing is
  followed through a symbolic link) is theirs, and the replacement is refused, naming
  it. An existing empty directory may be used. An existing output *file* is replaced
  only with ``force``, and never when it is also an input of the command.
- **One writer at a time.** The temporary ``.NAME.partial`` is the claim on ``NAME``: it
  carries an advisory lock (``fcntl.flock``) for as long as its process runs, so a second
  command writing to the same destination refuses at once, while a claim left by a killed
  process (unlocked) is cleared by the next command. A command that goes on writing into
  a finished directory (a sweep, a tuning study) holds the lock of its ``.ddmr.lock``
  (:func:`hold`), which stops any other command replacing it meanwhile.
- **Checked before the work.** The claim is made (the destination checked, the temporary
  output created) before a command simulates anything, so an unwritable or refused
  destination costs nothing. A destination given as a symbolic link is resolved first.

Problems are :class:`OutputError`, one line naming the option and the path.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import secrets
import shutil
import tempfile
from pathlib import Path

try:
    import fcntl
except ImportError:           # Windows: no advisory locks; the claim's name still guards
    fcntl = None

from .. import __version__
from .._files import FileReadError, open_regular, read_limited

MANIFEST = ".ddmr.json"
JOURNAL = ".ddmr.journal"     # files written into a results directory after it was made
HELD = ".ddmr.lock"           # locked while a command writes into a finished results directory
MANIFEST_FORMAT = 2           # 1 (before 2026-12): file names and glob patterns, no checksums
_LOCK = ".lock"
_MAX_MANIFEST_BYTES = 64 << 20


class OutputError(ValueError):
    """An output that cannot be written; the message is one line naming the option and path."""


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


def _rel_entries(directory: Path) -> tuple[list[str], list[str]]:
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
    return _rel_entries(directory)[0]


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
    files, dirs = _rel_entries(directory)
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
        raise _busy(option, shown)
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


# ---------------------------------------------------------------------------- claims

def _lock(fd: int) -> bool:
    """Take the advisory lock of ``fd`` without waiting; whether it was free."""
    if fcntl is None:
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    return True


def _busy(option: str, shown: str) -> OutputError:
    return OutputError(f"{option} {shown}: another ddmr command is writing it now; "
                       "wait for it to finish, or choose another destination")


def _claim_dir(out: Path, option: str, shown: str) -> tuple[Path, int]:
    """Create ``.NAME.partial`` beside ``out`` holding a locked ``.lock``; returns it and the fd.

    The directory is made and locked under a random name first and only then renamed to
    its claiming name, so no other command ever sees the claim unlocked while it is live.
    """
    claim = out.with_name(f".{out.name}.partial")
    for _ in range(3):
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.new-", dir=out.parent))
        fd = os.open(tmp / _LOCK, os.O_CREAT | os.O_RDWR, 0o644)
        _lock(fd)
        try:
            os.rename(tmp, claim)
        except OSError:                     # a claim exists: live, or left by a killed command
            os.close(fd)
            shutil.rmtree(tmp, ignore_errors=True)
            _clear_stale_dir(claim, option, shown)
            continue
        claim.chmod(0o755)                  # mkdtemp makes it private; a results directory is not
        return claim, fd
    raise _busy(option, shown)


def _clear_stale_dir(claim: Path, option: str, shown: str) -> None:
    try:
        fd = os.open(claim / _LOCK, os.O_RDWR)
    except FileNotFoundError:
        if claim.is_dir() and not (claim / _LOCK).exists() and not any(claim.iterdir()):
            claim.rmdir()                   # an empty claim: a command killed while making it
            return
        raise _busy(option, shown) from None   # being committed this very moment
    except OSError:
        raise _busy(option, shown) from None
    try:
        if not _lock(fd):
            raise _busy(option, shown)
        stale = Path(tempfile.mkdtemp(prefix=f".{claim.name}.stale-", dir=claim.parent))
        os.rename(claim, stale)
        shutil.rmtree(stale, ignore_errors=True)
    finally:
        os.close(fd)


def _claim_file(out: Path, option: str, shown: str) -> tuple[Path, int]:
    """Create and lock ``.NAME.partial`` beside ``out`` (linked into place only once locked)."""
    claim = out.with_name(f".{out.name}.partial")
    for _ in range(3):
        fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.new-", dir=out.parent)
        _lock(fd)
        try:
            os.link(tmp, claim)
        except FileExistsError:
            os.close(fd)
            os.unlink(tmp)
            try:
                old = os.open(claim, os.O_RDWR)
            except FileNotFoundError:
                continue
            try:
                if not _lock(old):
                    raise _busy(option, shown)
                os.unlink(claim)            # left by a killed command
            finally:
                os.close(old)
            continue
        except OSError:                     # no hard links here (some network file systems)
            os.replace(tmp, claim)
        else:
            os.unlink(tmp)
        os.chmod(claim, 0o644)
        return claim, fd
    raise _busy(option, shown)


# ---------------------------------------------------------------------------- public API

@dataclasses.dataclass
class Target:
    """An output being written: write into ``tmp``; ``replaced`` is set once it is in place."""

    path: Path
    tmp: Path
    shown: str = ""              # the path as the user gave it
    replaced: bool = False
    kept: Path | None = None     # where files that appeared during a replacement were kept


def hold(directory: Path | str, option: str = "--out", shown: str | None = None) -> int:
    """Take the lock of ``directory``'s ``.ddmr.lock`` (created if need be) for as long as the
    returned descriptor is open: a command that goes on writing into a results directory
    holds it, so no other command replaces or writes the directory meanwhile."""
    path = Path(directory) / HELD
    try:
        fd = os.open(path, os.O_CREAT | os.O_RDWR | getattr(os, "O_NOFOLLOW", 0), 0o644)
    except OSError as exc:
        raise OutputError(f"{option} {shown or directory}: cannot open {path.name}: {exc.strerror or exc}") from None
    if not _lock(fd):
        os.close(fd)
        raise _busy(option, shown or str(directory))
    return fd


def is_held(directory: Path | str) -> bool:
    """Whether a running command holds ``directory``'s lock (:func:`hold`)."""
    if fcntl is None:
        return False
    try:
        fd = os.open(Path(directory) / HELD, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0))
    except OSError:
        return False
    try:
        if not _lock(fd):
            return True
        fcntl.flock(fd, fcntl.LOCK_UN)
        return False
    finally:
        os.close(fd)


def _write_manifest(claim: Path, kind: str) -> None:
    files, dirs = _rel_entries(claim)
    entries = {}
    for rel in files:
        if rel in (_LOCK, MANIFEST, JOURNAL):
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
    yielding if ``out`` may not be written (see the module docstring). On any exception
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
    claim, fd = _claim_dir(out, option, shown)
    target = Target(out, claim, shown)
    try:
        if out.is_dir():
            _check_replaceable_dir(out, shown, option, force)
        yield target
        _write_manifest(claim, kind)
        os.unlink(claim / _LOCK)
        if out.is_dir() and any(out.iterdir()):
            _check_replaceable_dir(out, shown, option, force)   # again: it may have changed meanwhile
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
            os.rename(out, old)
            os.rename(claim, out)
            target.replaced = True
            target.kept = _remove_owned(old)
        else:
            if out.is_dir():
                out.rmdir()
            os.rename(claim, out)
    except BaseException:
        shutil.rmtree(claim, ignore_errors=True)
        raise
    finally:
        os.close(fd)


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
    claim, fd = _claim_file(out, option, shown)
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
