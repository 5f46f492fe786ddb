"""The vectorisable sin/cos against numpy's (the C library's)."""

import numba
import numpy as np
import pytest

from ddmr._vecmath import SINCOS_MAX_ABS, sincos


@numba.njit
def _many(x, out):
    for i in range(x.shape[0]):
        out[i, 0], out[i, 1] = sincos(x[i])


@pytest.mark.parametrize("span, tol", [(1.0, 4e-16), (1e3, 4e-16), (SINCOS_MAX_ABS, 2e-15)])
def test_sincos_matches_libm(span, tol):
    x = np.random.default_rng(0).uniform(-span, span, 400_000)
    x[:9] = [0.0, -0.0, np.pi / 4, np.pi / 2, np.pi, -np.pi, 3 * np.pi / 2, 2 * np.pi, 1e-300]
    out = np.empty((x.size, 2))
    _many(x, out)
    assert np.max(np.abs(out[:, 0] - np.sin(x))) <= tol
    assert np.max(np.abs(out[:, 1] - np.cos(x))) <= tol
    # the identity holds to a few roundings as well (a check independent of libm)
    assert np.max(np.abs(out[:, 0] ** 2 + out[:, 1] ** 2 - 1.0)) <= 1e-15


def test_sincos_quadrants_are_exact_at_multiples_of_half_pi():
    out = np.empty((4, 2))
    _many(np.array([0.0, np.pi / 2, np.pi, 3 * np.pi / 2]), out)
    assert np.allclose(out, [[0, 1], [1, 0], [0, -1], [-1, 0]], atol=1e-15)
