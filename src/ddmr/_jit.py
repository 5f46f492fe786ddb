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

import numba

jit = numba.njit(cache=True, error_model="numpy")
jit_inline = numba.njit(cache=True, error_model="numpy", inline="always")
