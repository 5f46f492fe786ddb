"""Writing outputs so that ddmr never loses a file it did not write.

Every command writes its output (a results directory or one file) under a hidden
temporary name beside its destination and renames it into place when complete, so an
interrupted command leaves nothing that looks finished. Around that:

- **Only its own files are ever removed.** A results directory holds a manifest,
  ``.ddmr.json``, listing every file ddmr wrote into it. An existing ``--out`` that is not
  a ddmr results directory is refused; one that is is replaced only with ``force=True``
  (``--force``), and only if it holds nothing but the files of its manifest. An existing
  empty directory may be used. An existing output *file* is replaced only with ``force``,
  and never when it is also an input of the command.
- **One writer at a time.** The temporary ``.NAME.partial`` is the claim on ``NAME``: it
  carries an advisory lock (``fcntl.flock``) for as long as its process runs, so a second
  command writing to the same destination refuses at once, while a claim left by a killed
  process (unlocked) is cleared by the next command.
- **Checked before the work.** The claim is made (the destination checked, the temporary
  output created) before a command simulates anything, so an unwritable or refused
  destination costs nothing.

Problems are :class:`OutputError`, one line naming the option and the path.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fnmatch
import json
import os
import shutil
import tempfile
from pathlib import Path

try:
    import fcntl
except ImportError:           # Windows: no advisory locks; the claim's name still guards
    fcntl = None

from .. import __version__

MANIFEST = ".ddmr.json"
_LOCK = ".lock"


class OutputError(ValueError):
    """An output that cannot be written; the message is one line naming the option and path."""


# ---------------------------------------------------------------------------- checks

def _rel_files(directory: Path) -> list[str]:
    """Every non-directory entry under ``directory`` (symbolic links included, not followed),
    as sorted POSIX paths relative to it."""
    out = []
    for root, dirs, files in os.walk(directory):
        rel = Path(root).relative_to(directory)
        out += [(rel / f).as_posix() for f in files]
        out += [(rel / d).as_posix() for d in dirs if (Path(root) / d).is_symlink()]
    return sorted(out)


def read_manifest(directory: Path) -> dict | None:
    """The manifest of a ddmr results directory, or ``None`` if ``directory`` is not one."""
    try:
        doc = json.loads((Path(directory) / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return None
    if not (isinstance(doc, dict) and isinstance(doc.get("kind"), str)
            and isinstance(doc.get("files"), list) and all(isinstance(f, str) for f in doc["files"])):
        return None
    return doc


def foreign_files(directory: Path, manifest: dict) -> list[str]:
    """The files under ``directory`` that its manifest does not list (patterns allowed)."""
    owned = set(manifest["files"]) | {MANIFEST}
    patterns = [p for p in manifest.get("patterns", []) if isinstance(p, str)]
    return [f for f in _rel_files(directory)
            if f not in owned and not any(fnmatch.fnmatchcase(f, p) for p in patterns)]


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
    if not force:
        raise OutputError(f"{option} {shown}: holds earlier ddmr results ({manifest['kind']}); "
                          "use --force to replace them, or choose a new directory")
    foreign = foreign_files(out, manifest)
    if foreign:
        raise OutputError(f"{option} {shown}: holds files ddmr did not write ({_shown(foreign)}); "
                          "move them out first, or choose a new directory")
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
        out = Path(os.path.abspath(path))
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


@contextlib.contextmanager
def output_directory(out: Path | str, *, kind: str, force: bool = False, option: str = "--out",
                     patterns: tuple[str, ...] = ()):
    """Claim the results directory ``out`` and yield a :class:`Target` to write into.

    ``kind`` ("run", "reproduction", "sweep") goes into the manifest, with every file
    written into ``target.tmp`` and any glob ``patterns`` of files the directory will
    gain later (a sweep's chunks). Raises :class:`OutputError` before yielding if ``out``
    may not be written (see the module docstring). On any exception inside the block
    (Ctrl-C included) the temporary directory is removed and ``out`` is left as it was.
    """
    out, shown = _resolve(out, option)
    cwd = Path(os.path.abspath(os.getcwd()))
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
        files = [f for f in _rel_files(claim) if f != _LOCK]
        (claim / MANIFEST).write_text(json.dumps(dict(
            ddmr_version=__version__, kind=kind, files=files, patterns=list(patterns)), indent=1) + "\n")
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


def _remove_owned(old: Path) -> Path | None:
    """Remove the manifest's files of a replaced directory; returns it if anything else is left."""
    manifest = read_manifest(old) or {"files": [], "patterns": []}
    keep = set(foreign_files(old, manifest))
    for f in _rel_files(old):
        if f not in keep:
            (old / f).unlink(missing_ok=True)
    for root, dirs, _ in sorted(os.walk(old, topdown=False), key=lambda w: -len(w[0])):
        for d in dirs:
            with contextlib.suppress(OSError):
                (Path(root) / d).rmdir()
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


def atomic_file(path: Path | str, write) -> None:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then rename it to ``path``.

    For files inside an output being written (a sweep's chunks and tables), where the
    directory is already the command's own. On any exception ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, 0o644)   # mkstemp makes it private; an output file is not
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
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
