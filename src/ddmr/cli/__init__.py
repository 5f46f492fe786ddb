"""Command line: ``ddmr init | validate | run | sweep | compare | schema | reproduce | report | animate | plant``.

User errors print one line, ``ddmr: error: ...``, to stderr and exit with status 2; no
traceback, and no output file is left behind (outputs are written to a temporary
file or directory and renamed into place when complete).

One module per command or family of commands: :mod:`.plant`, :mod:`.validate` (init,
validate, schema), :mod:`.run`, :mod:`.reproduce`, :mod:`.sweep`, :mod:`.compare`,
:mod:`.analyze`, :mod:`.tune`, :mod:`.report` (report, animate); :mod:`.common` what they
share; :mod:`.parser` the argument parser; here :func:`main`, the entry point, with its
handling of errors, Ctrl-C, closed pipes and closed streams.
"""

from __future__ import annotations

import contextlib
import os
import sys

from .._lazy import exports
from .common import EXIT_DIVERGED, EXIT_USAGE, UserError

__all__ = ["EXIT_DIVERGED", "EXIT_USAGE", "UserError", "build_parser", "main", "read_inputs_csv"]
_LAZY = {"build_parser": "parser", "read_inputs_csv": "plant"}


# The parser and the commands are imported when main() first needs them (PEP 562): the
# entry point is in its `try` within milliseconds of starting, so that a Ctrl-C at any
# moment is one line.
__getattr__, _ = exports(__name__, _LAZY)


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status.

    A user error (:class:`UserError`, or an output that may not be written) prints one
    ``ddmr: error:`` line per problem and returns 2; Ctrl-C returns 130, a closed pipe on
    stdout (``ddmr ... | head``) 141, as a shell reports SIGPIPE; an I/O error names its
    file. ``DDMR_DEBUG=1`` shows the traceback of an unexpected error instead. A standard
    stream the shell closed (``ddmr validate X >&-``, ``2>&-``) is taken as the null device
    (:func:`_open_closed_streams`): the command runs as with ``>/dev/null`` and returns its
    own status.
    """
    _open_closed_streams()
    sys.unraisablehook = _interrupt_again
    import ddmr
    ddmr.ANNOUNCE_COMPILES = True
    ddmr.ANNOUNCE_USER_CODE = True          # "ddmr: loading user code FILE" (ddmr.control.user)
    try:
        from ..analysis.outputs import OutputError
        try:
            args = getattr(sys.modules[__name__], "build_parser")().parse_args(argv)   # (a test may patch it)
            for option in ("out", "figures", "resume", "inputs"):
                if getattr(args, option, None) == "":
                    raise UserError(f"--{option}: an empty path; give a file or directory name")
            try:
                status = args.func(args)
            except SystemExit as exc:           # only user code calls it (a plug-in's law, a worker's)
                raise UserError(f"user code called sys.exit({exc.code!r}) while ddmr ran; nothing was "
                                "written") from None
        except OutputError as exc:
            raise UserError(str(exc)) from None
        sys.stdout.flush()                      # a closed pipe shows here, not at exit
        return status
    except UserError as exc:
        for line in str(exc).splitlines():      # one line per problem
            print(f"ddmr: error: {line}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("ddmr: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader went away: say nothing more, and keep Python from complaining at exit
        with contextlib.suppress(OSError):
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        return 141
    except OSError as exc:
        if os.environ.get("DDMR_DEBUG"):
            raise
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"ddmr: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_USAGE
    except MemoryError:
        print("ddmr: error: out of memory; make the run, sweep or animation smaller", file=sys.stderr)
        return EXIT_DIVERGED
    except Exception as exc:
        # Python may wrap a Ctrl-C in another error on its way out (a KeyboardInterrupt in a
        # class's __set_name__ becomes a RuntimeError): it is still an interrupt
        if _interrupted(exc):
            print("ddmr: interrupted", file=sys.stderr)
            return 130
        raise


def _open_closed_streams() -> None:
    """Each of ``sys.stdin``, ``sys.stdout``, ``sys.stderr`` that Python left ``None`` (the
    shell closed its descriptor: ``>&-``) becomes the null device, opened on that very
    descriptor, so that no file the command opens later takes descriptor 1 or 2 (where
    output meant for the terminal would land in it)."""
    for fd, name in ((0, "stdin"), (1, "stdout"), (2, "stderr")):
        if getattr(sys, name) is not None:
            continue
        mode = "r" if fd == 0 else "w"
        try:
            os.fstat(fd)            # open, but not to Python: leave it, write nowhere
            setattr(sys, name, open(os.devnull, mode, encoding="utf-8"))
            continue
        except OSError:
            pass
        null = os.open(os.devnull, os.O_RDONLY if fd == 0 else os.O_WRONLY)
        if null != fd:
            os.dup2(null, fd)
            os.close(null)
        setattr(sys, name, open(fd, mode, encoding="utf-8", errors="backslashreplace", closefd=False))


def _interrupt_again(unraisable, _default=sys.unraisablehook) -> None:
    """A Ctrl-C that lands in a callback Python cannot raise from (numba's compiler calls
    back into Python through ctypes) is printed as "Exception ignored" with a traceback,
    and the command goes on. Deliver it again instead, where Python can raise it."""
    if isinstance(unraisable.exc_value, KeyboardInterrupt):
        import signal
        signal.raise_signal(signal.SIGINT)
        return
    _default(unraisable)


def _interrupted(exc: BaseException) -> bool:
    """Whether ``exc`` was caused by a KeyboardInterrupt, however deep in its chain."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False

