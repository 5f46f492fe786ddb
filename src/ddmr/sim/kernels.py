"""The compiled kernels for a controller: ddmr's own dispatchers for its own loops and
laws (specialised by numba on each law's type, cached with ddmr), with copies of the lane
kernels for a law other than KBBC; copies of every kernel for a user's loop or law (see
:func:`ddmr._jit.copies`).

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
    numba type is what counts).

    For ddmr's own loops and laws, ddmr's own dispatchers, which numba specialises on each
    law's type and caches with ddmr (a law's run compiles only what reads the controller:
    the plant's periods, the metrics and the noise are shared by every law); only the lane
    kernels, which read the constants out of flat rows by the templates ``CC0`` and ``RUN_CC0``, are copies
    for a law other than KBBC (:func:`_copied`), cached apart. For a user's loop or law,
    copies of every kernel that takes the controller, cached apart (:func:`cache_dir`): a
    user's type in the index of ddmr's own cache would make it unreadable to every process
    that has not imported the user's file."""
    from .._jit import ready
    from ..control.protocol import loop_of, tracking_of
    from . import lanes
    ready()
    key = kernel_key(cc)
    if key == kernel_key(lanes.RUN_CC0):
        return _specialised()
    if key not in _COPIES:
        from .._jit import copies
        from .._layout import kind_leaves, strided_reader
        lane_cc = lanes.lane_consts(cc)
        reader = strided_reader(lane_cc, lanes.LANES, given=kind_leaves(lane_cc), name="read_cc")
        overrides = {"CC0": lane_cc, "RUN_CC0": cc, "read_cc": reader}
        law, loop = tracking_of(cc.track), loop_of(cc.loop)
        users = not (law.builtin and loop.builtin)
        made = copies(_copied(_specialised(), overrides, users=users), overrides=overrides,
                      cache_dir=cache_dir(loop, law) if users else cache_dir(law))
        _COPIES[key] = {**_specialised(), **made}
    return _COPIES[key]


def _copied(found: dict, overrides: dict, *, users: bool) -> dict:
    """The dispatchers of ``found`` to copy: those that read a global of ``overrides`` (the
    lane kernels' template), with ``users`` those that take the controller's constants
    (a parameter ``cc``: compiled for a user's type), and every one that calls one of those
    (by name). The others (the plant's periods, the metrics, the noise) never see the
    controller and stay ddmr's own, compiled and cached once for every controller."""
    names = {n: set(d.py_func.__code__.co_names) for n, d in found.items()}
    def params(d):
        code = d.py_func.__code__
        return code.co_varnames[:code.co_argcount]
    takes_cc = {n for n, d in found.items() if "cc" in params(d)}
    need = {n for n, used in names.items() if used & set(overrides)} | (takes_cc if users else set())
    grew = True
    while grew:
        more = {n for n, used in names.items() if n not in need and used & need}
        grew = bool(more)
        need |= more
    return {n: found[n] for n in need}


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
