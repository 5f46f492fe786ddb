"""The compiled kernels for a velocity loop: numba's cached ones for the loops that ship with
ddmr, fresh uncached copies for a user's (see :func:`ddmr._jit.uncached`).

Every compiled function that takes a controller's constants must be called through here:
a user's loop type in a cached function's index would make that index unreadable to every
process that has not imported the user's file.
"""

from __future__ import annotations

# every compiled function that reads the controller constants' type (``_CC0``, ``_read_cc``)
# or calls one that does, so that a user's copies call each other's copies
_NAMES = {"engine": ("_sample", "_run_segment", "_run_kernel"),
          "batch": ("_lane_controller", "_lanes_sample", "_lanes_group", "_lanes_kernel", "_batch_kernel"),
          "tracking": ("controller_eval", "controller_init")}


def _modules():
    from ..control import tracking
    from . import batch, engine
    return {"engine": engine, "batch": batch, "tracking": tracking}


def kernels(loop_cls, template) -> dict:
    """``{name: dispatcher}`` of the engine's and the batch engine's kernels for ``loop_cls``;
    ``template``: controller constants of one of its runs (their type is what counts)."""
    if getattr(loop_cls, "builtin", False):
        mods = _modules()
        return {n: getattr(mods[m], n) for m, names in _NAMES.items() for n in names}
    if loop_cls not in _USER:
        from .._jit import uncached
        from .._layout import strided_reader
        mods = _modules()
        reader = strided_reader(template, mods["batch"].LANES, head=True, name="read_cc")
        _USER[loop_cls] = uncached({n: getattr(mods[m], n) for m, names in _NAMES.items() for n in names},
                                   overrides={"_CC0": template, "_read_cc": reader})
    return _USER[loop_cls]


_USER: dict = {}
