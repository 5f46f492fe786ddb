"""Reading the files a user names: regular files only, and never more than a limit.

Every path ddmr reads (scenario and sweep files, waypoint and inputs CSVs, the files of a
results directory) goes through :func:`open_regular` or :func:`read_limited`. Anything but a
regular file, symbolic links followed, is refused before a byte is read: a FIFO with no
writer would block for ever, ``/dev/zero`` never ends, a directory is no file. The file is
opened without blocking (``O_NONBLOCK``: opening a FIFO for reading otherwise waits for a
writer), then ``fstat``-ed, so what is checked is what is read.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path
from typing import BinaryIO

_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))


class FileReadError(ValueError):
    """A path that cannot be read as a file. ``kind``: ``"missing"``, ``"not-regular"``,
    ``"too-large"`` (``size``: its size in bytes, ``None`` if it grew while read) or ``"os"``;
    ``reason``: one line saying why, without the path (``str()`` puts the path first)."""

    def __init__(self, path, kind: str, reason: str, *, size: int | None = None, limit: int | None = None):
        self.path, self.kind, self.reason, self.size, self.limit = Path(path), kind, reason, size, limit
        super().__init__(f"{path}: {reason}")


def describe_mode(mode: int) -> str:
    """What a file of ``mode`` is (``"a directory"``, ``"a FIFO (named pipe)"``, ...)."""
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def _not_regular(path, mode: int, what: str) -> FileReadError:
    return FileReadError(path, "not-regular", f"is {describe_mode(mode)}, not {what}")


def open_regular(path: Path | str, what: str = "a file", *, follow: bool = True) -> BinaryIO:
    """``path`` opened for reading in binary, if it is a regular file (after following
    symbolic links; with ``follow=False`` a link is refused, ``kind = "os"``); else
    :class:`FileReadError` (``what`` names what it should be, as in "is a FIFO (named pipe),
    not a scenario file")."""
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOCTTY", 0) | getattr(os, "O_CLOEXEC", 0)
    if not follow:
        flags |= getattr(os, "O_NOFOLLOW", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise FileReadError(path, "missing", "no such file") from None
    except OSError as exc:
        if exc.errno in (errno.ENXIO, errno.EISDIR, errno.EOPNOTSUPP):     # a socket, say
            try:
                mode = os.stat(path).st_mode
            except OSError:
                mode = stat.S_IFREG
            if not stat.S_ISREG(mode):
                raise _not_regular(path, mode, what) from None
        raise FileReadError(path, "os", f"cannot read it: {exc.strerror or exc.__class__.__name__}") from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise _not_regular(path, mode, what)
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_limited(path: Path | str, limit: int, what: str = "a file", *, follow: bool = True) -> bytes:
    """The bytes of the regular file ``path``, at most ``limit`` of them: :class:`FileReadError`
    for anything else, ``kind = "too-large"`` for a larger file (read no further than
    ``limit + 1`` bytes, so a file that grows while read is caught too); ``follow`` as
    :func:`open_regular`'s."""
    with open_regular(path, what, follow=follow) as fh:
        try:
            size = os.fstat(fh.fileno()).st_size
            if size > limit:
                raise FileReadError(path, "too-large", f"{size:,} bytes is larger than the limit for {what} "
                                    f"({limit:,} bytes)", size=size, limit=limit)
            data = fh.read(limit + 1)
        except OSError as exc:
            raise FileReadError(path, "os", f"cannot read it: {exc.strerror or exc.__class__.__name__}") from None
    if len(data) > limit:
        raise FileReadError(path, "too-large", f"larger than the limit for {what} ({limit:,} bytes)", limit=limit)
    return data
