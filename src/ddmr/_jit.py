"""The one place that decides how kernels are compiled.

Every physics and control kernel is a plain Python function on floats and small
arrays, compiled with numba. ``error_model="numpy"`` lets a diverging run produce
``inf``/``nan`` (which the engine detects and reports) instead of raising inside the
compiled loop. ``cache=True`` keeps the machine code across processes. The small
kernels are inlined into their callers (``inline="always"``, at numba's IR level):
called through numba's calling convention instead, a plant right-hand side costs
about 3.5 times as much.
Set ``NUMBA_DISABLE_JIT=1`` to run the very same functions as pure Python.
"""

import warnings

import numba
from numba.core.errors import NumbaIRAssumptionWarning

# numba's pedantic SSA check flags the variables of a function inlined twice over (a
# controller's law, inlined through the generated dispatch of ddmr.control.protocol); the
# code is correct (the engines' results are tested bit for bit), the warning is noise.
warnings.filterwarnings("ignore", category=NumbaIRAssumptionWarning)

jit = numba.njit(cache=True, error_model="numpy")
jit_inline = numba.njit(cache=True, error_model="numpy", inline="always")


def uncached(dispatchers: dict, overrides: dict | None = None) -> dict:
    """Copies of the compiled functions ``{name: dispatcher}``, compiled afresh in each
    process and never cached, that call each other's copies wherever one calls another by
    its ``name``, and see ``overrides`` ({global name: value}) for the globals of those
    names they read. For kernels specialised on a user's controller: numba's cache looks only
    at the kernel's own file, so a cached kernel would miss an edit to the user's law."""
    import types

    spaces: dict[int, dict] = {}
    out = {}
    for name, d in dispatchers.items():
        f = d.py_func
        space = spaces.setdefault(id(f.__globals__), dict(f.__globals__))
        copy = types.FunctionType(f.__code__, space, f.__name__, f.__defaults__, f.__closure__)
        out[name] = numba.njit(**{k: v for k, v in d.targetoptions.items() if k != "nopython"})(copy)
    for space in spaces.values():
        for name, value in {**out, **(overrides or {})}.items():
            if name in space:
                space[name] = value
    return out
