"""Shared helpers for the physics / controller tests.

Only independent references live here: a high-accuracy scipy solve of the plant ODE with
piecewise-constant inputs, with the input convention of :func:`ddmr.replay` (row ``k`` is
held on ``[t_k, t_{k+1})``). The ODE is integrated stretch by stretch between the times
where the input changes, so that no input jump ever falls inside a solver step, and read
out at the rows with the solver's dense output.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ddmr.model import plant_derivative


def _piecewise_ivp(plant, t, inputs, *, method="DOP853", rtol=1e-13, atol=1e-14, y0=None,
                   plant_after=None, t_switch=np.inf):
    """State of ``plant`` at every ``t[k]`` from rest (or ``y0``).

    ``plant_after`` replaces ``plant`` from ``t_switch`` on (a payload event); ``t_switch``
    is then an extra break point of the integration.
    """
    t = np.asarray(t, dtype=float)
    inputs = np.asarray(inputs, dtype=float)
    s = np.zeros(plant.n_state) if y0 is None else np.asarray(y0, dtype=float)
    # break points: where the held input changes, and the switch time
    change = [0] + [k for k in range(1, len(t) - 1) if np.any(inputs[k] != inputs[k - 1])]
    breaks = sorted(set([t[k] for k in change] + [t[-1]]
                        + ([t_switch] if t[0] < t_switch < t[-1] else [])))
    out = np.full((len(t), plant.n_state), np.nan)
    out[0] = s
    for ta, tb in zip(breaks[:-1], breaks[1:]):
        k = int(np.searchsorted(t, ta, side="right")) - 1       # row whose input holds here
        u = inputs[k]
        p = plant_after if (plant_after is not None and ta >= t_switch) else plant
        rows = np.nonzero((t > ta) & (t <= tb))[0]
        sol = solve_ivp(lambda _t, y, u=u, p=p: plant_derivative(y, u, p), (ta, tb), s,
                        method=method, rtol=rtol, atol=atol, dense_output=True)
        assert sol.success, sol.message
        s = sol.y[:, -1].copy()
        if rows.size:
            out[rows] = sol.sol(t[rows]).T
            if t[rows[-1]] == tb:
                out[rows[-1]] = s
    return out


@pytest.fixture(scope="session")
def piecewise_ivp():
    """``piecewise_ivp(plant, t, inputs, method=..., rtol=..., atol=...)`` -> states (n, n_state)."""
    return _piecewise_ivp


def _unicycle_ivp(trajectory, law, q0, t_eval):
    """The unicycle ``ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω`` under the tracking law
    ``law(e_x, e_y, e_θ, v_r, ω_r) -> (v, ω)`` (robot-frame errors, the heading error wrapped
    to (-π, π]), solved by scipy to 1e-12 from the pose ``q0``: (3, len(t_eval))."""
    def rhs(t, q):
        x, y, th = q
        xr, yr, thr, vr, wr = trajectory.sample(np.array([t]))[0, :5]
        ex = math.cos(th) * (xr - x) + math.sin(th) * (yr - y)
        ey = -math.sin(th) * (xr - x) + math.cos(th) * (yr - y)
        v, w = law(ex, ey, math.atan2(math.sin(thr - th), math.cos(thr - th)), vr, wr)
        return [v * math.cos(th), v * math.sin(th), w]

    sol = solve_ivp(rhs, (float(t_eval[0]), float(t_eval[-1])), list(q0), t_eval=t_eval, rtol=1e-12, atol=1e-12,
                    method="DOP853")
    assert sol.success, sol.message
    return sol.y


@pytest.fixture(scope="session")
def unicycle_ivp():
    """``unicycle_ivp(trajectory, law, q0, t_eval)`` -> the poses (3, n) (:func:`_unicycle_ivp`)."""
    return _unicycle_ivp


@pytest.fixture(scope="module")
def forget_user_loops():
    """A user's loop registers itself in this process: the modules after the one that uses
    this see the registry, the loaded files and the compiled kernels as they were."""
    from ddmr.control import protocol, user
    from ddmr.sim import kernels
    saved = [(d, dict(d)) for d in (protocol.REGISTRY, protocol._BY_CONSTS, user._LOADED, kernels._COPIES)]
    yield
    for d, before in saved:
        d.clear()
        d.update(before)
