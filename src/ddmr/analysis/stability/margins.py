"""The loop broken at the plant input, one channel at a time: the linearised plant and
controller, the loop transfer, margins and the stable gain range (see
:mod:`ddmr.analysis.stability`)."""

from __future__ import annotations

import math

import numpy as np

from ...model.plant import N_STATE
from ...control.tracking import INFO_LABELS, N_CTRL_STATE

from .linear import AnalysisError, EngineMap, LoopModel, MARGINAL, Pieces, inner_channel, jacobian, pole_labels


def _plant_map(plant, T: float, substeps: int, integrator: str, s0: np.ndarray, u0: np.ndarray):
    """``(A, B)`` of one control period of the compiled plant step, the input held, at the
    state ``s0`` and input ``u0`` (physical states only)."""
    from ...sim.engine import plant_step
    from ...sim.integrators import get_integrator
    tab = get_integrator(integrator)
    pc = plant.consts()
    n_st = tab.b.shape[0]
    stages, tmp = np.empty((n_st, N_STATE)), np.empty(N_STATE)
    n = plant.n_state

    def f(w):
        s = s0.copy()
        s[:n] = w[:n]
        u = np.array(w[n:n + 2])
        for _ in range(substeps):
            plant_step(s, u, pc, T / substeps, tab.a, tab.b, stages, tmp)
        return s[:n]
    D = jacobian(f, np.concatenate([s0[:n], u0]))
    return D[:, :n], D[:, n:]


def _controller_map(eng: EngineMap, x: np.ndarray, n: int):
    """``(K_s, K_c, G_s, G_c)``: ∂u/∂s, ∂u/∂xc, ∂ẋc/∂s, ∂ẋc/∂xc of the compiled cascade at
    the equilibrium (measured state = true state, no noise)."""
    from ...model.plant import N_MEASURED
    ev = eng.kern["controller_eval"]
    ref, cc, pn = eng.ref[0], eng.run.cc, eng.run.pn
    dxc, info = np.empty(N_CTRL_STATE), np.empty(len(INFO_LABELS))

    def f(w):
        m = np.zeros(N_MEASURED)
        m[:n] = w[:n]
        m[n:] = x[n:N_MEASURED]
        u_r, u_l = ev(m, np.ascontiguousarray(w[n:]), ref, cc, pn, dxc, info)
        return np.concatenate([[u_r, u_l], dxc])
    D = jacobian(f, np.concatenate([x[:n], x[N_STATE:N_STATE + N_CTRL_STATE]]))
    return D[:2, :n], D[:2, n:], D[2:, :n], D[2:, n:]


_TO_SD = np.array([[0.5, 0.5], [0.5, -0.5]])      # (u_R, u_L) -> (u_Σ, u_Δ)


_FROM_SD = np.array([[1.0, 1.0], [1.0, -1.0]])    # (u_Σ, u_Δ) -> (u_R, u_L)


def pieces(spec, m: LoopModel, *, plant=None, outer: bool = True) -> Pieces:
    """The plant, controller and delay of the linearised loop ``m``, put together; the
    closed loop they make against the engine's map (``assembled_error``). ``outer=False``:
    the velocity loops alone, the tracking law's commands held at the equilibrium (the
    controller's dependence on the pose cut, and the pose states, which then feed nothing
    back, dropped)."""
    plant = spec.plant if plant is None else plant
    h0 = spec.sim_kwargs["control_period_s"] / spec.sim_kwargs["substeps"]
    substeps = max(1, int(math.ceil(m.period_s / h0 - 1e-9)))
    eng = EngineMap(spec, plant, m.period_s, m.speed_m_s, substeps)
    x = m.equilibrium
    eng.step(x)
    u0 = eng.command()
    n, nc, d, T = plant.n_state, N_CTRL_STATE, eng.delay, m.period_s
    Ap, Bp = _plant_map(plant, T, substeps, spec.sim_kwargs["integrator"], x[:N_STATE].copy(), u0)
    Ks, Kc, Gs, Gc = _controller_map(eng, x, n)
    if not outer:
        Ks[:, :3] = 0.0
        Gs[:, :3] = 0.0
    # state (plant n, controller nc, queue 2d); u = Ks p + Kc xc; applied a = u (d = 0) or q_d
    N = n + nc + 2 * d
    A, B, C = np.zeros((N, N)), np.zeros((N, 2)), np.zeros((2, N))
    P, Cs, Q = slice(0, n), slice(n, n + nc), n + nc
    Ku = np.zeros((2, N))
    Ku[:, P], Ku[:, Cs] = Ks, Kc
    if d == 0:
        applied = Ku
    else:
        applied = np.zeros((2, N))
        applied[:, Q + 2 * (d - 1):Q + 2 * d] = np.eye(2)
        A[Q:Q + 2] = Ku
        for j in range(1, d):
            A[Q + 2 * j:Q + 2 * j + 2, Q + 2 * (j - 1):Q + 2 * j] = np.eye(2)
    A[P] = Ap @ np.eye(n, N) + Bp @ applied
    A[Cs] = np.eye(nc, N, n) + T * (Gs @ np.eye(n, N) + Gc @ np.eye(nc, N, n))
    B[P] = Bp @ _FROM_SD
    C[:] = _TO_SD @ applied
    # the engine's states (x, y, θ, v, ω, [i], odo, energies, controller, queue) -> these
    full = list(range(n)) + list(range(N_STATE, N_STATE + nc)) + list(range(N_STATE + nc, N_STATE + nc + 2 * d))
    where = {j: i for i, j in enumerate(full)}
    labels = pole_labels(spec, eng.delay)
    stray = [lab for lab in m.labels if labels.index(lab) not in where]
    if stray:       # the odometer or an energy that seemed to act: round-off on absurd numbers
        raise AnalysisError(f"the linearisation is numerically degenerate at v = {m.speed_m_s:g} m/s: "
                            f"{', '.join(stray)} (bookkeeping that acts on nothing) moves the loop; the robot's or "
                            "the gains' values are too far from a physical robot's to linearise")
    keep = [where[labels.index(lab)] for lab in m.labels]
    Ak = A[np.ix_(keep, keep)]
    err = float(np.abs(Ak - m.closed).max() / max(1.0, np.abs(m.closed).max())) if outer else math.nan
    if not outer:
        keep = [k for k, lab in zip(keep, m.labels) if lab not in ("x", "y", "theta")]
        Ak = A[np.ix_(keep, keep)]
    return Pieces(Ak, B[keep], C[:, keep], keep, err)


def loop_transfer(p: Pieces, channel: str, T: float):
    """``L(z)`` of the loop broken at the plant input of ``channel`` (``"v"``: u_Σ,
    ``"omega"``: u_Δ), the other closed, as a python-control state space (negative feedback:
    the loop closes as 1 + L)."""
    import control
    c = 0 if channel == "v" else 1
    A = p.A - p.B[:, [c]] @ p.C[[c]]             # p.A closes both channels: open channel c
    return -control.ss(A, p.B[:, [c]], p.C[[c]], np.zeros((1, 1)), T)


def frequency_response(L, w_rad_s: np.ndarray) -> np.ndarray:
    """``L(e^{jωT})`` of a discrete SISO state space at the frequencies ``w_rad_s``."""
    A, B, C, D = (np.asarray(M, dtype=float) for M in (L.A, L.B, L.C, L.D))
    z = np.exp(1j * np.asarray(w_rad_s) * L.dt)
    eye = np.eye(A.shape[0])
    return np.array([(C @ np.linalg.solve(zk * eye - A, B))[0, 0] + D[0, 0] for zk in z])


def margins(L) -> dict:
    """Gain margin (factor and dB), phase margin [deg] and their crossover frequencies
    [rad/s] of the discrete loop ``L`` (negative feedback, 1 + L), from its frequency
    response up to the Nyquist frequency π/T, crossings refined by bisection: the phase
    margin at the gain crossover (|L| = 1) where it is smallest, the gain margin 1/|L| at the
    phase crossover (L real and negative, the Nyquist frequency included) nearest to 0 dB;
    inf where there is no crossover. (``control.margin`` of python-control 0.10 misplaces the
    crossovers of a loop with a delay, a pole at z = 0; ``tests/analysis/test_stability.py``
    checks these against closed forms.)"""
    T = float(L.dt)
    nyq = math.pi / T
    w = np.unique(np.concatenate([np.logspace(math.log10(nyq) - 6, math.log10(nyq), 6000),
                                  np.linspace(0.5 * nyq, nyq, 2000)]))
    Lw = frequency_response(L, w)

    def refine(g, a, b):
        ga = g(a)
        for _ in range(60):
            mid = 0.5 * (a + b)
            gm = g(mid)
            if (gm > 0) == (ga > 0):
                a, ga = mid, gm
            else:
                b = mid
        return 0.5 * (a + b)

    def at(x):
        return frequency_response(L, np.array([x]))[0]
    mag = np.abs(Lw) - 1.0
    gain_x = [refine(lambda x: abs(at(x)) - 1.0, w[i], w[i + 1]) for i in np.flatnonzero(np.diff(np.sign(mag)))]
    pm, wcp = math.inf, math.nan
    for x in gain_x:
        phase = math.degrees(np.angle(at(x)))             # in (−180, 180]
        margin = 180.0 + phase if phase <= 0 else phase - 180.0
        if abs(margin) < abs(pm):
            pm, wcp = margin, x
    im = Lw.imag
    phase_x = [refine(lambda x: at(x).imag, w[i], w[i + 1]) for i in np.flatnonzero(np.diff(np.sign(im)))]
    phase_x = [x for x in phase_x if at(x).real < 0.0]
    if at(nyq).real < 0.0:
        phase_x.append(nyq)
    gm, wcg = math.inf, math.nan
    for x in phase_x:
        g = 1.0 / abs(at(x).real)
        if abs(math.log(g)) < abs(math.log(gm)) if math.isfinite(gm) else True:
            gm, wcg = g, x
    return dict(gain_margin=float(gm), gain_margin_db=20.0 * math.log10(gm) if math.isfinite(gm) else math.inf,
                phase_margin_deg=float(pm), phase_crossover_rad_s=float(wcg), gain_crossover_rad_s=float(wcp))


def gain_range(p: Pieces, channel: str, *, k_min: float = 1e-4, k_max: float = 1e4) -> dict:
    """The loop gains ``k`` (a factor on channel ``channel``'s command, the other closed) for
    which the channel's velocity loop is stable, by the spectral radius of its poles of
    ``A_open + k B C`` (the channels are decoupled on a straight line): the
    interval that holds ``k = 1`` (or, for an unstable loop, the nearest one): ``low``,
    ``high`` (``0``, ``inf`` where it reaches the end of the scan ``k_min .. k_max``) and
    ``stable_at_1``. ``high`` is the gain margin of a stable loop (``low`` its lower one)."""
    c = 0 if channel == "v" else 1
    A_open = p.A - p.B[:, [c]] @ p.C[[c]]
    BC = p.B[:, [c]] @ p.C[[c]]

    other = "omega" if channel == "v" else "v"

    def ok(k):                            # the poles of this channel (the other's do not move)
        vals, vecs = np.linalg.eig(A_open + k * BC)
        mine = [abs(vals[i]) for i in range(len(vals)) if inner_channel(vecs[:, i], p) != other]
        return max(mine, default=0.0) < 1.0 - MARGINAL
    ks = np.logspace(math.log10(k_min), math.log10(k_max), 481)
    flags = np.array([ok(k) for k in ks])
    if not flags.any():
        return dict(low=math.nan, high=math.nan, stable_at_1=False)

    def edge(a, b):                       # ok(a) != ok(b): bisect in log k
        fa = ok(a)
        for _ in range(50):
            m = math.sqrt(a * b)
            if ok(m) == fa:
                a = m
            else:
                b = m
        return math.sqrt(a * b)
    runs, start = [], None
    for i, f in enumerate(flags):
        if f and start is None:
            start = i
        if start is not None and (not f or i == len(ks) - 1):
            runs.append((start, i if f else i - 1))
            start = None
    one = int(np.searchsorted(ks, 1.0))

    def distance(r):
        return 0 if ks[r[0]] <= 1.0 <= ks[r[1]] else min(abs(r[0] - one), abs(r[1] - one))
    a, b = min(runs, key=distance)
    low = 0.0 if a == 0 else edge(ks[a - 1], ks[a])
    high = math.inf if b == len(ks) - 1 else edge(ks[b], ks[b + 1])
    return dict(low=low, high=high, stable_at_1=bool(ok(1.0)))
