"""``sin`` and ``cos`` in plain arithmetic, so that loops over runs compile to SIMD code.

LLVM cannot vectorise a loop that calls the C library's ``sin``/``cos`` (numba's PyPI
build has no vector math library), and the plant's right-hand side needs both at every
integrator stage. :func:`sincos` is fdlibm's kernel (the ``__kernel_sin``/``__kernel_cos``
minimax polynomials on ``[−π/4, π/4]``) after a three-part Cody-Waite reduction by
``π/2``, with the quadrant chosen by arithmetic, not branches. Its absolute error is below
4e-16 for ``|x| <= 1e3`` and below 2e-15 for ``|x| <= 1e6`` (``tests/test_vecmath.py``
measures it against numpy); beyond ``1e6`` the reduction degrades, and the engine treats
a heading past ``±1e6`` rad as a divergence.
"""

import math

from ._jit import jit_inline

SINCOS_MAX_ABS = 1e6   # rad; see the module docstring

_TWO_OVER_PI = 0.63661977236758134308
_PIO2_1 = 1.57079632673412561417e+00    # π/2 in three parts (fdlibm's rem_pio2)
_PIO2_2 = 6.07710050650619224932e-11
_PIO2_3 = 2.02226624879595063154e-21
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11


@jit_inline
def sincos(x):
    """``(sin x, cos x)`` for ``x`` [rad], vectorisable (see the module docstring).

    >>> s, c = sincos(1.0)
    >>> abs(s - math.sin(1.0)) < 1e-15 and abs(c - math.cos(1.0)) < 1e-15
    True
    """
    n = math.floor(x * _TWO_OVER_PI + 0.5)
    r = ((x - n * _PIO2_1) - n * _PIO2_2) - n * _PIO2_3       # x − n π/2, |r| <= π/4
    z = r * r
    s = r + r * z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    c = 1.0 - 0.5 * z + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
    q = n - 4.0 * math.floor(n * 0.25)                       # quadrant 0..3
    odd = q - 2.0 * math.floor(q * 0.5)                      # 1 in quadrants 1 and 3
    sn = s + odd * (c - s)
    cs = c + odd * (s - c)
    sign_s = 1.0 - 2.0 * math.floor(q * 0.5)                 # − in quadrants 2, 3
    q1 = q + 1.0
    sign_c = 1.0 - 2.0 * (math.floor(q1 * 0.5) - 2.0 * math.floor(q1 * 0.25))   # − in 1, 2
    return sign_s * sn, sign_c * cs


@jit_inline
def fmax(a, b):
    """``max(a, b)`` with Python's rule (``a`` unless ``b > a``) as a select: numba's
    builtin ``max`` is a call that stops LLVM from vectorising the loop around it.

    >>> fmax(1.0, 2.0), fmax(2.0, 1.0)
    (2.0, 2.0)
    """
    return b if b > a else a
