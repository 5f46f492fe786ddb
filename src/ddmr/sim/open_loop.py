"""Open-loop replay (:func:`replay`): the plant driven by given wheel inputs, held between their times."""

from __future__ import annotations

import math

import numpy as np

from .._jit import jit
from ..model.params import Payload
from ..model.plant import N_STATE, Plant
from .inputs import check_positive
from .integrators import get_integrator
from .sample import diverged, plant_step


@jit
def _replay_kernel(t_in, u_in, pc_pre, pc_post, t_payload, h_max, a, b, s0, out):
    s = s0.copy()
    stages = np.empty((b.shape[0], N_STATE))
    tmp = np.empty(N_STATE)
    u = np.empty(2)
    n = t_in.shape[0]
    out[0] = s
    for k in range(n - 1):
        u[0] = u_in[k, 0]
        u[1] = u_in[k, 1]
        t0, t1 = t_in[k], t_in[k + 1]
        # split the interval where the payload lands
        for seg in range(2):
            if seg == 0:
                ta, tb = t0, min(t1, max(t0, t_payload))
            else:
                ta, tb = max(t0, t_payload), t1
            if tb <= ta:
                continue
            pc = pc_post if ta >= t_payload else pc_pre
            n_sub = max(1, int(math.ceil((tb - ta) / h_max - 1e-9)))   # >= 1: a very short interval too
            h = (tb - ta) / n_sub
            for _ in range(n_sub):
                plant_step(s, u, pc, h, a, b, stages, tmp)
        out[k + 1] = s
        if diverged(s):
            return k + 2
    return n


def replay(plant: Plant, t_s, inputs, *, payload: Payload | None = None,
           max_step_s: float = 2.5e-4, integrator: str = "rk4", max_steps: int = 200_000_000,
           initial_state=None, totals: bool = False) -> np.ndarray:
    """Drive the plant open-loop with given wheel inputs, from rest at the origin (or from
    ``initial_state``, ``plant.n_state`` values).

    Parameters
    ----------
    t_s : array_like (n,)
        Strictly increasing times [s]; input row ``k`` is held on ``[t_k, t_{k+1})``.
    inputs : array_like (n, 2)
        ``(u_R, u_L)`` [V] for DC motors or ``(τ_R, τ_L)`` [N m] for ideal torque.
    max_step_s : float
        Largest integrator step [s] (default 0.25 ms, see ``tests/sim``).
    max_steps : int
        Most integrator steps in all (default 2e8: 50,000 s of inputs at 0.25 ms, about 30 s
        at the 6-8 million RK4 steps per second of one core); more raise ``ValueError``
        before any work.
    totals : bool
        Return the whole kernel state (:data:`ddmr.model.plant.KERNEL_STATE`: with the
        odometer, the energies, the squared integrals and the peaks since ``t_0``).

    Returns
    -------
    ndarray (n, plant.n_state), or (n, N_STATE) with ``totals``
        The state at each ``t_k`` (row 0 is the initial state). Raises
        ``FloatingPointError`` naming the time if the state diverges, ``ValueError`` for
        inputs that are not finite, times that do not increase, or more than ``max_steps``
        integrator steps.

    >>> x = replay(Plant(), [0.0, 1.0], [[6.0, 6.0], [0.0, 0.0]])
    >>> x.shape
    (2, 7)
    """
    t = np.array(t_s, dtype=float)              # (copies: writable and C-ordered, one compiled signature
    u = np.array(inputs, dtype=float)           # whether the caller's arrays were read-only or not)
    if t.ndim != 1 or u.shape != (t.shape[0], 2):
        raise ValueError(f"`t_s` (n,) and `inputs` (n, 2) must match, got {t.shape} and {u.shape}.")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(u))):
        raise ValueError("`t_s` and `inputs` must be finite.")
    with np.errstate(over="ignore", invalid="ignore"):    # -1e308 to 1e308 spans inf: still increasing
        back = np.diff(t) <= 0
    if back.any():
        k = int(np.argmax(back)) + 1
        raise ValueError(f"`t_s` must be strictly increasing; row {k} has t={t[k]} after {t[k - 1]}.")
    check_positive("max_step_s", max_step_s)
    tab = get_integrator(integrator)
    if payload is None:
        t_pay, post = math.inf, plant
    else:
        t_pay, post = payload.time_s, plant.with_payload(payload.mass_kg, payload.offset_m,
                                                         payload.lateral_offset_m, payload.inertia_kgm2)
    # the kernel's step count, counted first in floating point (an int would overflow)
    with np.errstate(over="ignore", invalid="ignore"):
        span = np.diff(t)
        steps = np.maximum(1.0, np.ceil(span / max_step_s - 1e-9)).sum() + (t[0] < t_pay < t[-1])
        if steps > max_steps:
            total = t[-1] - t[0]
            raise ValueError(
                f"the inputs span {total:.3g} s (t = {t[0]:.6g} to {t[-1]:.6g}): {steps:.3g} integrator steps "
                f"of {1e3 * max_step_s:g} ms, more than the limit of {max_steps:.3g} "
                f"({max_steps * max_step_s:,.0f} s of inputs; about {max_steps / 6.5e6:.0f} s of computing); "
                "shorten the time span")
    s0 = np.zeros(N_STATE)
    if initial_state is not None:
        init = np.asarray(initial_state, dtype=float)
        if init.shape != (plant.n_state,) or not np.all(np.isfinite(init)):
            raise ValueError(f"`initial_state` must be {plant.n_state} finite values {plant.state_labels}, "
                             f"got {initial_state!r}.")
        s0[: plant.n_state] = init
    out = np.full((t.shape[0], N_STATE), np.nan)
    rows = _replay_kernel(t, u, plant.consts(), post.consts(), float(t_pay), float(max_step_s),
                          tab.a, tab.b, s0, out)
    if rows < t.shape[0]:
        raise FloatingPointError(f"the state diverged by t={t[rows - 1]} s: {out[rows - 1].tolist()}")
    return out if totals else out[:, : plant.n_state]
