"""Fixed-step explicit Runge-Kutta schemes, as Butcher tableaus.

The engine picks one by name from :data:`INTEGRATORS` (as scipy's ``METHODS``). Stage
times must be 0, 1/2 or 1 of the step: the engine samples the reference on a half-step
grid for the continuous-time controller mode.

A tableau is the one definition of its scheme: the single-run loop steps arrays with it
(:func:`rk_combine`, :func:`rk_update`), and :func:`tuple_step` writes the same step out on
tuples of scalars, which a loop over the batch engine's lanes vectorises.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._jit import jit_inline, njit


class Tableau(NamedTuple):
    """``a`` (s, s) strictly lower triangular, ``b`` (s,), ``c`` (s,), and the classical order."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    order: int


def _tableau(a, b, c, order) -> Tableau:
    return Tableau(np.array(a, float), np.array(b, float), np.array(c, float), order)


INTEGRATORS: dict[str, Tableau] = {
    "euler": _tableau([[0.0]], [1.0], [0.0], 1),
    "heun": _tableau([[0, 0], [1, 0]], [0.5, 0.5], [0, 1], 2),
    "midpoint": _tableau([[0, 0], [0.5, 0]], [0, 1], [0, 0.5], 2),
    "rk4": _tableau([[0, 0, 0, 0], [0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 1, 0]],
                    [1 / 6, 1 / 3, 1 / 3, 1 / 6], [0, 0.5, 0.5, 1], 4),
}


def get_integrator(name: str) -> Tableau:
    """The tableau called ``name``; ``ValueError`` naming the choices otherwise."""
    try:
        return INTEGRATORS[name]
    except KeyError:
        raise ValueError(f"unknown integrator {name!r}; expected one of {tuple(INTEGRATORS)}.") from None


@jit_inline
def rk_combine(y, h, a_row, stages, n_prev, n, out):
    """``out[:n] = y[:n] + h Σ_{j < n_prev} a_row[j] stages[j, :n]`` (a stage's argument)."""
    for m in range(n):
        acc = 0.0
        for j in range(n_prev):
            acc += a_row[j] * stages[j, m]
        out[m] = y[m] + h * acc


@jit_inline
def rk_update(y, h, b, stages, n):
    """``y[:n] += h Σ_i b[i] stages[i, :n]`` (the step's final combination)."""
    for m in range(n):
        acc = 0.0
        for j in range(b.shape[0]):
            acc += b[j] * stages[j, m]
        y[m] += h * acc


def tuple_step(name: str, tab: Tableau, rates, n: int, args: str):
    """One step of ``tab`` for ``rates(s, ARGS) -> n-tuple``, written out on ``n``-tuples:
    ``name(s, ARGS, h)`` returns the state one step ``h`` on, the arguments held.

    The same floating-point operations, in the same order, as :func:`rk_combine` and
    :func:`rk_update` with ``tab`` (for finite rates: the terms of zero coefficients add
    exact zeros there and are left out here; a coefficient of 1 multiplies exactly).
    Generated as straight-line code (:func:`ddmr.model.state.state_function`'s way).
    """
    def combination(coefs, k: int) -> str:
        terms = [f"k{j}[{k}]" if a == 1.0 else f"{float(a)!r} * k{j}[{k}]" for j, a in enumerate(coefs) if a != 0.0]
        return " + ".join(terms) if terms else "0.0"

    def stage(coefs) -> str:
        return "(" + ", ".join(f"s[{k}] + h * ({combination(coefs, k)})" for k in range(n)) + ",)"

    lines = [f"def {name}(s, {args}, h):"]
    for i in range(tab.b.shape[0]):
        arg = "s" if i == 0 else stage(tab.a[i, :i])
        lines.append(f"    k{i} = rates({arg}, {args})")
    lines.append(f"    return {stage(tab.b)}")
    ns: dict = {"rates": rates}
    exec("\n".join(lines) + "\n", ns)
    return njit(inline="always", error_model="numpy")(ns[name])      # (not cached: no source file)
