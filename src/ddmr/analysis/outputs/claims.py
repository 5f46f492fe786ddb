"""One writer at a time: the claim ``.NAME.partial`` on a destination, with its advisory lock,
a claim left by a killed command cleared, and the lock of a finished directory that a
command goes on writing into (``.ddmr.lock``, :func:`hold`); and :class:`OutputError`,
what every refusal of an output is."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

try:
    import fcntl
except ImportError:           # Windows: no advisory locks; the claim's name still guards
    fcntl = None

HELD = ".ddmr.lock"           # locked while a command writes into a finished results directory
CLAIM_LOCK = ".lock"           # in a claimed directory: locked for as long as its command writes it


class OutputError(ValueError):
    """An output that cannot be written; the message is one line naming the option and path."""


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


def busy_error(option: str, shown: str) -> OutputError:
    return OutputError(f"{option} {shown}: another ddmr command is writing it now; "
                       "wait for it to finish, or choose another destination")


def claim_dir(out: Path, option: str, shown: str) -> tuple[Path, int]:
    """Create ``.NAME.partial`` beside ``out`` holding a locked ``.lock``; returns it and the fd.

    The directory is made and locked under a random name first and only then renamed to
    its claiming name, so no other command ever sees the claim unlocked while it is live.
    """
    claim = out.with_name(f".{out.name}.partial")
    for _ in range(3):
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.new-", dir=out.parent))
        fd = os.open(tmp / CLAIM_LOCK, os.O_CREAT | os.O_RDWR, 0o644)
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
    raise busy_error(option, shown)


def _clear_stale_dir(claim: Path, option: str, shown: str) -> None:
    try:
        fd = os.open(claim / CLAIM_LOCK, os.O_RDWR)
    except FileNotFoundError:
        if claim.is_dir() and not (claim / CLAIM_LOCK).exists() and not any(claim.iterdir()):
            claim.rmdir()                   # an empty claim: a command killed while making it
            return
        raise busy_error(option, shown) from None   # being committed this very moment
    except OSError:
        raise busy_error(option, shown) from None
    try:
        if not _lock(fd):
            raise busy_error(option, shown)
        stale = Path(tempfile.mkdtemp(prefix=f".{claim.name}.stale-", dir=claim.parent))
        os.rename(claim, stale)
        shutil.rmtree(stale, ignore_errors=True)
    finally:
        os.close(fd)


def claim_file(out: Path, option: str, shown: str) -> tuple[Path, int]:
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
                    raise busy_error(option, shown)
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
    raise busy_error(option, shown)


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
        raise busy_error(option, shown or str(directory))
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
