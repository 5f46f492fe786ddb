"""The integrator's step against the plant: the modes a run's integrator steps, and the
number of steps per control period that resolves them (``simulation.substeps``).

**The step against the plant.** The plant is integrated with a fixed step
``h = control_period_s / substeps``. Its stiff part is linear: with ``i_Σ = i_R + i_L``,
``i_Δ = i_R − i_L``, ``k_τ = η N K_t``, ``k_e = K_b N`` (SPEC §1.2-1.3),

::

    M_v v̇ = m_c d ω² + k_τ i_Σ / R − 2 b v / R²
    M_ω ω̇ = −m_c d ω v + L k_τ i_Δ / R − 2 b L² ω / R²
    L_a i̇_j = u_j − R_a i_j − k_e ω_j,     ω_R,L = (v ± L ω) / R

and the pose ``(x, y, θ)`` only integrates ``(v, ω)`` (a nilpotent block of the Jacobian:
its eigenvalues are 0). :func:`plant_jacobian` is the exact Jacobian of this right-hand
side; its eigenvalues ``λ`` (at rest they are those of the common-mode pair ``(v, i_Σ)``,
``λ² + (R_a/L_a + 2b/(R² M_v)) λ + 2 (k_τ k_e + b R_a)/(R² M_v L_a) = 0``, and of the
differential pair ``(ω, i_Δ)``, the same with ``L² / M_ω`` for ``1 / M_v``) are taken at
rest and across the speeds the motors can reach, for each payload phase of the REAL plant
(the mismatch included: it is what is integrated). With a continuous-time controller its
filters are integrated by the same scheme and add their rates ``−1/τ``.

An explicit Runge-Kutta step multiplies a mode ``e^{λt}`` by its stability function
``R(z)``, ``z = hλ`` (RK4: ``1 + z + z²/2 + z³/6 + z⁴/24``) where the exact solution
multiplies it by ``e^z``. The relative error of one step is ``|R(z) e^{−z} − 1|``; over one
time constant of the mode (``1/|λ|`` of simulated time, ``1/|z|`` steps: a decaying mode is
gone after a few, an oscillating one turns one radian) it adds up to

::

    E(z) = |R(z) e^{−z} − 1| / |z|            (RK4: ≈ |z|⁴ / 120 for small z)

A step is accepted when ``E(hλ) <= STEP_TOLERANCE = 1e-4`` for every mode (for RK4 on a
real mode: ``h|λ| <= 0.31``). That implies stability with a wide margin (``|R(hλ)| <=
|e^{hλ}| (1 + 1e-4 |hλ|) < 1`` for a decaying mode, where RK4's real stability limit is
``h|λ| = 2.785``), and it is ten times tighter than the 0.1 % to which a run's energy must
match a fine-step replay of its held voltages. ``substeps = "auto"`` is the smallest count
whose step is accepted; an explicit count is refused past ``REFUSE_TOLERANCE = 1e-3`` (the
0.1 % itself: "auto" keeps a factor 10 of margin, a count chosen by hand may use it). "auto"
gives 4 for the paper's robot and assumed motor at 1 kHz (``E`` = 5.7e-5
with 4 substeps, 1.9e-4 with 3; 36 at 100 Hz), 9 at 1 kHz and 86 at 100 Hz for the 3 kg,
24 V robot of the tests (``L_a/R_a = 0.375 ms``, fastest mode ``1/2645 s``). The criterion
is the integrator's own: Heun needs 45 steps where RK4 needs 4, Euler 5,436.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np

from ...model.plant import OMEGA, STATE_BOUNDS, V, Plant
from ...sim.integrators import get_integrator


#: The largest error a step may make on a mode, accumulated over one time constant of it
#: (``E`` in the module docstring).
STEP_TOLERANCE = 1e-4
#: An explicit ``simulation.substeps`` is refused past this error (the 0.1 % to which a run's
#: energy must match a fine-step replay); ``"auto"`` keeps ten times below it.
REFUSE_TOLERANCE = 1e-3
#: The most integrator steps per control period (``simulation.substeps``' upper bound).
MAX_SUBSTEPS = 10_000
#: The simulator's divergence bounds on v [m/s] and omega [rad/s]: those of
#: :mod:`ddmr.sim.engine` (the plant's state bounds), without importing the engine.
V_MAX_M_S, OMEGA_MAX_RAD_S = STATE_BOUNDS[V], STATE_BOUNDS[OMEGA]
_SCHEME = {"rk4": "RK4", "euler": "Euler", "heun": "Heun", "midpoint": "midpoint"}
_FILTERS = {"derivative_filter_s": "derivative filter", "tracking_time_s": "anti-windup tracking time",
            "equivalent_filter_s": "equivalent-control filter", "error_filter_s": "error-rate filter"}


class Mode(NamedTuple):
    """A mode the integrator must resolve: its eigenvalue ``rate`` [1/s] and what it is."""

    rate: complex
    what: str

    @property
    def time_constant_s(self) -> float:
        return 1.0 / abs(self.rate)


# ---------------------------------------------------------------- the plant, linearised

def plant_jacobian(plant: Plant, *, theta: float = 0.0, v: float = 0.0, omega: float = 0.0,
                   currents=(0.0, 0.0)) -> np.ndarray:
    """``∂ṡ/∂s`` of the plant's physical state (:attr:`Plant.state_labels`: 7 with DC motors,
    5 with ideal torque) at heading ``theta``, speeds ``v, omega`` and armature ``currents``
    [A]; exact (the right-hand side is linear in the currents and does not depend on the
    inputs, saturation and the driver's current limit aside), away from a wheel whose
    ``i ω`` changes sign: a wheel the motor drives has the gain ``η N K_t``, one that drives
    its motor ``N K_t / η`` (:func:`ddmr.model.plant.gear_torque`).

    >>> J = plant_jacobian(Plant())
    >>> round(float(J[5, 5]), 6)                      # −R_a / L_a
    -1100.0
    """
    c = plant.consts()
    n = plant.n_state
    J = np.zeros((n, n))
    st, ct = math.sin(theta), math.cos(theta)
    J[0, 2], J[0, 3] = -v * st, ct
    J[1, 2], J[1, 3] = v * ct, st
    J[2, 4] = 1.0
    J[3, 3] = -2.0 * c.b / (c.R * c.R * c.M_v)
    J[3, 4] = 2.0 * c.m_c_d * omega / c.M_v
    J[4, 3] = -c.m_c_d * omega / c.M_w
    J[4, 4] = (-c.m_c_d * v - 2.0 * c.b * c.L * c.L / (c.R * c.R)) / c.M_w
    if plant.is_dc:
        w_r, w_l = (v + c.L * omega) / c.R, (v - c.L * omega) / c.R
        g_r, g_l = (c.k_tau if i * w >= 0.0 else c.k_tau / (c.eta * c.eta)
                    for i, w in zip(currents, (w_r, w_l)))
        J[3, 5], J[3, 6] = g_r / (c.R * c.M_v), g_l / (c.R * c.M_v)
        J[4, 5], J[4, 6] = c.L * g_r / (c.R * c.M_w), -c.L * g_l / (c.R * c.M_w)
        J[5, 3] = J[6, 3] = -c.k_emf / (c.R * c.L_a)
        J[5, 4] = -c.k_emf * c.L / (c.R * c.L_a)
        J[6, 4] = -J[5, 4]
        J[5, 5] = J[6, 6] = -c.R_a / c.L_a
    return J


def plant_phases(plant: Plant, payloads=()) -> list[Plant]:
    """The plant before and after each payload landing, in time order (as the engine runs them)."""
    out = [plant]
    for p in sorted(payloads, key=lambda p: p.time_s):
        if p.mass_kg > 0.0:
            out.append(out[-1].with_payload(p.mass_kg, p.offset_m))
    return out


def _operating_speeds(plant: Plant, v_max: float, omega_max: float) -> list[tuple[float, float]]:
    """Rest and the corners and edge midpoints of the speeds the robot can reach: the motors'
    no-load envelope with DC motors, at least ``v_max, omega_max``, at most the simulator's
    divergence bounds (beyond them a run stops: :data:`ddmr.sim.engine.V_MAX_M_S`, ...)."""
    c = plant.consts()
    if plant.is_dc:
        wheel = c.u_max / c.k_emf                      # no-load wheel speed [rad/s]
        v_max = max(v_max, c.R * wheel)
        omega_max = max(omega_max, c.R * wheel / c.L)
    v_max, omega_max = min(v_max, V_MAX_M_S), min(omega_max, OMEGA_MAX_RAD_S)
    return [(a * v_max, b * omega_max) for a in (-1.0, -0.5, 0.0, 0.5, 1.0)
            for b in (-1.0, -0.5, 0.0, 0.5, 1.0) if abs(a) + abs(b) <= 1.0]


def _blocks(plant: Plant, speeds) -> np.ndarray:
    """The (v, ω, i_R, i_L) block of :func:`plant_jacobian` (the pose rows only integrate
    (v, ω): their eigenvalues are 0) at each ``(v, ω)`` of ``speeds``: (P, k, k), the motors
    driving the wheels; with a lossy gearbox (η < 1) then the same P with the wheels driving
    the motors: (2P, k, k)."""
    c = plant.consts()
    v, w = np.array(speeds, dtype=float).T
    k = plant.n_state - 3
    J = np.zeros((v.size, k, k))
    J[:, 0, 0] = -2.0 * c.b / (c.R * c.R * c.M_v)
    J[:, 0, 1] = 2.0 * c.m_c_d * w / c.M_v
    J[:, 1, 0] = -c.m_c_d * w / c.M_w
    J[:, 1, 1] = (-c.m_c_d * v - 2.0 * c.b * c.L * c.L / (c.R * c.R)) / c.M_w
    if plant.is_dc:
        J[:, :, 2:] = plant_jacobian(plant)[3:, 5:]       # speed-independent entries
        J[:, 2:, :2] = plant_jacobian(plant)[5:, 3:5]
        if c.eta < 1.0:     # and with the wheels driving their motors (the gearbox's gain 1/η² higher)
            back = J.copy()
            back[:, :, 2:] = plant_jacobian(plant, v=1.0, currents=(-1.0, -1.0))[3:, 5:]
            J = np.concatenate([J, back])
    return J


def plant_modes(plants, *, v_max: float = 0.0, omega_max: float = 0.0) -> list[Mode]:
    """The fast eigenvalues of :func:`plant_jacobian` of each plant in ``plants`` across its
    operating speeds, each labelled (electrical or mechanical): those within a factor 2 of
    the fastest (the accepted step ``|hλ|`` varies by 15 % with the direction of ``λ``, so
    the slower ones never bind).

    Remembered for the last plants seen (a scenario's validation and its build ask for the
    same plants; a sweep asks once per draw)."""
    plants = list(plants)
    key = (tuple((p.consts(), p.is_dc, p.is_velocity, p.n_state) for p in plants), float(v_max), float(omega_max))
    modes = _MODES.get(key)
    if modes is None:
        if len(_MODES) >= 256:
            _MODES.clear()
        modes = _MODES[key] = _plant_modes(plants, v_max, omega_max)
    return list(modes)


_MODES: dict = {}


def _plant_modes(plants, v_max: float, omega_max: float) -> list[Mode]:
    found = []
    for plant in plants:
        if plant.is_velocity:            # the kinematic unicycle: no dynamics, no modes
            continue
        c = plant.consts()
        electrical = c.R_a / c.L_a if plant.is_dc else math.inf
        with np.errstate(all="ignore"):
            J = _blocks(plant, _operating_speeds(plant, v_max, omega_max))
            try:
                lams = np.linalg.eigvals(J).ravel() if np.all(np.isfinite(J)) else None
            except np.linalg.LinAlgError:
                lams = None
            if lams is None or not np.all(np.isfinite(lams)):
                # parameters at the edge of the floats: bound |λ| by the largest row sum
                lams = np.array([-float(np.max(np.sum(np.abs(J), axis=2)))])
        lams = np.asarray(lams, dtype=complex)
        found.append((lams[np.abs(lams) >= 1e-9], electrical))
    if not any(lams.size for lams, _ in found):
        return []
    fastest = max(float(np.max(np.abs(lams))) for lams, _ in found if lams.size)
    modes = {}
    for lams, electrical in found:
        for lam in lams[np.abs(lams) >= 0.5 * fastest].tolist():     # (in the order found, as before)
            what = "the motors' electrical mode" if abs(lam) >= 0.5 * electrical else "the robot's mechanical mode"
            modes.setdefault(complex(float(f"{lam.real:.6g}"), float(f"{abs(lam.imag):.6g}")), what)
    return [Mode(rate, what) for rate, what in modes.items()]


def controller_modes(controller, loop: str) -> list[Mode]:
    """The rate of the fastest filter of the controller in use, as a mode (continuous mode:
    the integrator steps the controller's states too)."""
    tau, field = controller.sample_period_limit_s(named=True)
    if not math.isfinite(tau):
        return []
    return [Mode(complex(-1.0 / tau, 0.0), f"the controller's {_FILTERS.get(field, field)} "
                                          f"(controller.{loop}.{field} = {tau:g} s)")]


# ---------------------------------------------------------------- the step

def stability_function(integrator: str, z) -> np.ndarray:
    """``R(z)`` of an explicit Runge-Kutta scheme, ``1 + z bᵀ (I − zA)⁻¹ 1``: one step of
    ``y' = λy`` multiplies ``y`` by ``R(hλ)``.

    >>> round(complex(stability_function("rk4", -1.0)).real, 12)     # 1 − 1 + 1/2 − 1/6 + 1/24
    0.375
    """
    tab = get_integrator(integrator)
    z = np.asarray(z, dtype=complex)
    stages = []
    for i in range(tab.b.shape[0]):
        stages.append(1.0 + z * sum(tab.a[i, j] * stages[j] for j in range(i)))
    return 1.0 + z * sum(tab.b[i] * stages[i] for i in range(tab.b.shape[0]))


def step_error(integrator: str, z) -> np.ndarray:
    """``E(z) = |R(z) e^{−z} − 1| / |z|``: the scheme's relative error on a mode ``e^{λt}``
    with ``z = hλ``, accumulated over one time constant ``1/|λ|`` (0 at ``z = 0``).

    >>> round(float(step_error("rk4", -0.1) / (0.1 ** 4 / 120 * math.exp(0.1))), 2)   # ≈ |z|⁴/120 e^{|z|}
    0.98
    """
    z = np.asarray(z, dtype=complex)
    safe = np.where(z == 0, 1.0, z)
    with np.errstate(over="ignore", invalid="ignore"):
        err = np.abs(stability_function(integrator, safe) * np.exp(-safe) - 1.0) / np.abs(safe)
    return np.where(z == 0, 0.0, np.where(np.isfinite(err), err, np.inf))


@functools.lru_cache(maxsize=1024)
def _crossing(integrator: str, tolerance: float, angle: float) -> float:
    """``|z|`` of the first crossing of ``step_error(z) = tolerance`` from ``z = 0`` along
    ``z = s e^{i angle}`` (``math.inf`` if none up to ``|z| = 1000``), by bisection."""
    direction = complex(math.cos(angle), math.sin(angle))
    grid = np.geomspace(1e-8, 1e3, 800)
    bad = np.flatnonzero(step_error(integrator, grid * direction) > tolerance)
    if bad.size == 0:
        return math.inf
    lo, hi = (0.0 if bad[0] == 0 else float(grid[bad[0] - 1])), float(grid[bad[0]])
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if step_error(integrator, mid * direction) > tolerance:
            hi = mid
        else:
            lo = mid
    return lo


def largest_step_s(modes, integrator: str = "rk4", tolerance: float = STEP_TOLERANCE) -> float:
    """The largest step [s] up to which ``step_error(h λ) <= tolerance`` for every mode
    (``math.inf`` without modes): along each mode's direction in the complex plane, the
    first crossing from ``h = 0``."""
    best = math.inf
    for m in modes:
        angle = round(math.atan2(m.rate.imag, m.rate.real), 2)      # E varies slowly with it
        best = min(best, _crossing(integrator, float(tolerance), angle) / abs(m.rate))
    return best


def substeps_needed(modes, period_s: float, integrator: str = "rk4", tolerance: float = STEP_TOLERANCE) -> int:
    """The smallest number of steps per ``period_s`` whose step resolves every mode to
    ``tolerance`` (>= 1)."""
    h = largest_step_s(modes, integrator, tolerance)
    if not math.isfinite(h):
        return 1
    if not h > 0.0 or period_s / h > 1e12:         # an absurdly stiff plant: "more than any limit"
        return 10 ** 12
    return max(1, math.ceil(period_s / h - 1e-9))


def _worst(modes, h: float, integrator: str) -> Mode:
    return max(modes, key=lambda m: float(step_error(integrator, h * m.rate)))


def substeps_problem(substeps: int, modes, period_s: float, integrator: str = "rk4") -> str | None:
    """``None`` if ``substeps`` steps per ``period_s`` resolve every mode, else the problem
    as one line naming the key, the step, the mode and the count that works."""
    h = period_s / substeps
    if not modes or float(np.max(step_error(integrator, h * np.array([m.rate for m in modes])))) <= REFUSE_TOLERANCE:
        return None
    m = _worst(modes, h, integrator)
    z = h * m.rate
    scheme = _SCHEME.get(integrator, integrator)
    least = substeps_needed(modes, period_s, integrator, REFUSE_TOLERANCE)
    auto = substeps_needed(modes, period_s, integrator)
    if m.rate.real < 0 and abs(complex(stability_function(integrator, z))) > 1.0:
        verdict = f"unstable on {m.what} (time constant {_ms(m.time_constant_s)})"
    else:
        verdict = (f"inaccurate on {m.what} (time constant {_ms(m.time_constant_s)}: {scheme}'s error "
                   f"{float(step_error(integrator, z)):.2g} per time constant, more than {REFUSE_TOLERANCE:g})")
    fix = f'use at least {least}, or "auto" ({auto})' if least <= MAX_SUBSTEPS else \
        "shorten simulation.control_period_s"
    return f"simulation.substeps: {substeps} gives a {_ms(h)} {scheme} step, {verdict}; {fix}"


def auto_substeps_problem(modes, period_s: float, integrator: str = "rk4") -> str | None:
    """``None`` if ``"auto"`` finds a count within :data:`MAX_SUBSTEPS`, else the problem."""
    need = substeps_needed(modes, period_s, integrator)
    if need <= MAX_SUBSTEPS:
        return None
    m = _worst(modes, period_s / MAX_SUBSTEPS, integrator)
    return (f'simulation.substeps: "auto" needs {need:,} {_SCHEME.get(integrator, integrator)} steps per '
            f"control period of {period_s:g} s against {m.what} (time constant {_ms(m.time_constant_s)}), "
            f"more than {MAX_SUBSTEPS:,}; shorten simulation.control_period_s"
            + ("" if integrator == "rk4" else ' or use simulation.integrator = "rk4"'))


def replay_step_s(plant: Plant, payloads=(), default_s: float = 2.5e-4) -> float:
    """The largest step [s] for an open-loop replay of ``plant`` (each payload phase):
    ``default_s``, or shorter where its modes need it (:func:`largest_step_s`)."""
    return min(default_s, largest_step_s(plant_modes(plant_phases(plant, payloads))))


def _ms(seconds: float) -> str:
    return f"{seconds * 1e3:.3g} ms"


def step_modes(plant: Plant, payloads, controller, *, loop: str, continuous: bool, trajectory=None,
               duration_s: float = 0.0) -> list[Mode]:
    """Every mode the run's integrator steps: the real plant's in each payload phase (at the
    speeds of its motors' envelope, or of the reference for ideal drives) and, in continuous
    mode, the controller's fastest filter."""
    v_max = omega_max = 0.0
    if trajectory is not None and not plant.is_dc:
        try:
            ref = trajectory.sample(np.linspace(0.0, duration_s, 2001))
            v_max, omega_max = 2.0 * float(np.max(np.abs(ref[:, 3]))), 2.0 * float(np.max(np.abs(ref[:, 4])))
        except ValueError:
            pass
    modes = plant_modes(plant_phases(plant, payloads), v_max=v_max, omega_max=omega_max)
    if continuous:
        modes += controller_modes(controller, loop)
    return modes
