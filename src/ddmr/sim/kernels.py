"""The compiled kernels for a controller: numba's cached ones for ddmr's velocity loops under
KBBC, copies specialised on the controller's type for another tracking law or a user's
loop (see :func:`ddmr._jit.copies`).

Every compiled function that takes a controller's constants must be called through here:
a user's loop type in the index of ddmr's own cache would make that index unreadable to
every process that has not imported the user's file.

The copies are cached in ``DDMR_CACHE_DIR`` (default ``~/.cache/ddmr``, or under
``XDG_CACHE_HOME``), in a directory named by a hash of a user's loop file and of ddmr's own
source: an edit to either compiles afresh, an unchanged pair loads in a fraction of a
second. (A helper module that the loop's file imports is not part of the hash: after
editing one, delete that directory.) Where no cache directory can be written, the copies
are compiled in each process.
"""

from __future__ import annotations

import hashlib
import inspect
import os
from pathlib import Path

# what the engines call from Python with a controller's constants
_ROOTS = {"loop": ("run_kernel", "run_segment"), "lanes": ("batch_kernel", "lanes_kernel"),
          "tracking": ("controller_init", "controller_eval")}


def _specialised() -> dict:
    """The dispatchers the kernels of every controller are made of (:func:`_reach`), once."""
    if not _ROOTS_REACH:
        _ROOTS_REACH.update(_reach())
    return dict(_ROOTS_REACH)


def _reach() -> dict:
    """``{name: dispatcher}``: the roots and every compiled function of ddmr that they reach
    (by the global names in their code), so that a user's copies call only each other. A
    function left out would be compiled for the user's type as ddmr's own, and its index
    in ddmr's cache would then break every process that has not imported the user's file
    (an inlined function left out inlines the original's callees)."""
    from numba.core.registry import CPUDispatcher

    from ..control import tracking
    from . import lanes, loop
    modules = {"loop": loop, "lanes": lanes, "tracking": tracking}
    todo = [getattr(modules[m], n) for m, names in _ROOTS.items() for n in names]
    found: dict = {}
    while todo:
        d = todo.pop()
        name = d.py_func.__name__
        if found.get(name, d) is not d:
            raise RuntimeError(f"two compiled functions named {name!r}: ddmr.sim.kernels needs one")
        if name in found:
            continue
        found[name] = d
        space = d.py_func.__globals__
        todo += [g for g in map(space.get, d.py_func.__code__.co_names)
                 if isinstance(g, CPUDispatcher) and (g.py_func.__module__ or "ddmr.").startswith("ddmr.")]
    return found


def kernels(cc) -> dict:
    """``{name: dispatcher}`` of the engine's and the batch engine's kernels for the
    controller constants ``cc`` (:class:`ddmr.control.tracking.ControllerConsts`; their
    numba type is what counts): ddmr's own for its default type (ddmr's velocity loops,
    which share one type, under KBBC), else copies specialised on that type, cached apart
    (:func:`cache_dir`)."""
    from .._jit import ready
    from ..control.protocol import loop_of, tracking_of
    from . import lanes
    ready()
    key = kernel_key(cc)
    if key == kernel_key(lanes.CC0):
        return _specialised()
    if key not in _COPIES:
        from .._jit import copies
        from .._layout import kind_leaves, strided_reader
        reader = strided_reader(cc, lanes.LANES, given=kind_leaves(cc), name="read_cc")
        _COPIES[key] = copies(_specialised(), overrides={"CC0": cc, "read_cc": reader},
                              cache_dir=cache_dir(loop_of(cc.loop), tracking_of(cc.track)))
    return _COPIES[key]


def kernel_key(cc) -> tuple:
    """What the kernels for ``cc`` are specialised on: the classes that make its numba type
    (every leaf a float but the kinds), cheap to compute. Runs of one key can share a call of
    one kernel; their kinds (which of ddmr's loops runs) may still differ."""
    from ..control.protocol import OneLoop
    return (type(cc.loop), type(cc.loop.consts) if isinstance(cc.loop, OneLoop) else None, type(cc.track.consts))


def cache_dir(*parts) -> Path | None:
    """The cache directory of the kernels for the velocity loop and tracking law ``parts``
    (their classes), created; None where none can be written or a user's part has no
    readable source file."""
    import numba

    root = os.environ.get("DDMR_CACHE_DIR") or Path(
        os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "ddmr"
    digest = hashlib.sha256()
    users = [c for c in parts if not getattr(c, "builtin", False)]
    for cls in users:
        try:
            digest.update(Path(inspect.getfile(cls)).read_bytes())
        except (OSError, TypeError):
            return None                 # defined where its source cannot be read: not cached
        digest.update(f"{cls.__module__}.{cls.__qualname__}".encode())
    digest.update(f"{[c.__qualname__ for c in parts]} numba {numba.__version__}".encode())
    from .._jit import source_hash
    digest.update(source_hash())
    stem = Path(inspect.getfile(users[0])).stem if users else "ddmr-" + "-".join(c.name for c in parts)
    where = Path(root) / "kernels" / f"{stem}-{digest.hexdigest()[:16]}"
    try:
        where.mkdir(parents=True, exist_ok=True)
        probe = where / ".writable"
        probe.touch()
    except OSError:
        return None
    return where


_COPIES: dict = {}
_ROOTS_REACH: dict = {}
