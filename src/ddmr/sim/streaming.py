"""Every metric of a run, defined once: running sums over the logged samples.

The batch engine's lanes add each sample as the runs go (:mod:`ddmr.sim.batch`); a
single run's log is reduced by the very same functions (:func:`series_metrics`, which
:func:`ddmr.analysis.metrics.run_metrics` calls). The accumulator layout is generated
(:func:`ddmr._layout.layout`). Integrals use the trapezoidal rule over the samples (one
per control period); the errors are those of the TRUE pose.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import jit, jit_inline, njit
from .._layout import layout
from .._vecmath import fmax
from ..model.plant import TOTAL_LABELS
from .metric_defs import METRIC_KEYS  # noqa: F401 (the metrics' slots, in the order declared there)
from .windows import MAX_LANDINGS


# Running sums of one run's metrics: ``acc[base + j * stride]`` for row j of these blocks.
_ACC = layout(
    ERR=15,             # per error (3): IAE, ISE, ITAE, Σe², max|e|
    EPREV=3,            # the previous sample's errors
    LATE=1,             # largest position error in the late window [m] (-1: none yet)
    OUT=1,              # last sample outside the capture radius (-1: none)
    SAT=1,              # samples at the supply limit
    LIM=1,              # samples in the command limiter
    TV=1,               # Σ |Δu_R| + |Δu_L|
    UPREV=2,            # the previous sample's u_R, u_L
    TPREV=1,            # the previous sample's time
    WIN=2 * MAX_LANDINGS)   # per landing window: largest position error, last sample outside
_A_ERR, _A_EPREV, _A_LATE, _A_OUT, _A_SAT, _A_LIM, _A_TV, _A_UPREV, _A_TPREV, _A_WIN = (
    _ACC[k] for k in ("ERR", "EPREV", "LATE", "OUT", "SAT", "LIM", "TV", "UPREV", "TPREV", "WIN"))
# the run's totals (ddmr.model.plant.TOTAL_LABELS, from its kernel state) the metrics read
_T_ENERGY, _T_COPPER, _T_GEAR, _T_FRICTION, _T_SUPPLY, _T_BRAKE, _T_TAU_SQ, _T_I_SQ, _T_TAU_PEAK, _T_I_PEAK = (
    TOTAL_LABELS.index(n) for n in ("electrical_energy", "copper_loss", "gear_loss", "friction_loss",
                                    "supply_loss", "brake_energy", "tau_R_sq", "i_R_sq", "tau_R_peak", "i_R_peak"))
_M = {k: j for j, k in enumerate(METRIC_KEYS)}
_M_TAU, _M_I, _M_GEAR, _M_WIN = _M["tau_R_peak_nm"], _M["i_R_peak_a"], _M["gear_loss_j"], _M["payload1_max_position_error_m"]
_M_LATE, _M_CAPTURE, _M_ENERGY, _M_SAT, _M_COPPER, _M_LIM, _M_TV = (_M[k] for k in (
    "max_position_error_late_m", "capture_time_s", "electrical_energy_j", "supply_saturated_fraction", "copper_loss_j",
    "command_limited_fraction", "control_total_variation_v_per_s"))
_M_FRICTION, _M_SUPPLY, _M_BRAKE, _M_SOURCE = (_M[k] for k in (
    "friction_loss_j", "supply_loss_j", "brake_energy_j", "supply_energy_j"))
N_ACC = _ACC["_total"]
assert METRIC_KEYS[:_ACC["EPREV"]] == tuple(f"e_{e}_{k}" for e in ("x", "y", "theta")
                                            for k in ("iae", "ise", "itae", "rms", "max"))
# the slots metrics_finish fills by offset, as the declarations order them
assert METRIC_KEYS[_M_TAU:_M_TAU + 4] == ("tau_R_peak_nm", "tau_R_rms_nm", "tau_L_peak_nm", "tau_L_rms_nm")
assert METRIC_KEYS[_M_I:_M_I + 4] == ("i_R_peak_a", "i_R_rms_a", "i_L_peak_a", "i_L_rms_a")
assert METRIC_KEYS[_M_WIN:] == tuple(f"payload{p}_{k}" for p in range(1, MAX_LANDINGS + 1)
                                     for k in ("max_position_error_m", "recovery_time_s"))


@jit_inline
def metrics_reset(acc, base, stride):
    for j in range(N_ACC):
        acc[base + j * stride] = 0.0
    acc[base + _A_LATE * stride] = -1.0
    acc[base + _A_OUT * stride] = -1.0
    for j in range(MAX_LANDINGS):
        acc[base + (_A_WIN + 2 * j) * stride] = -1.0
        acc[base + (_A_WIN + 2 * j + 1) * stride] = -1.0


@jit_inline
def _error_add(acc, base, stride, m, k, e, t, t_prev):
    a = base + 5 * m * stride
    ep = acc[base + (_A_EPREV + m) * stride]
    acc[a + 3 * stride] += e * e
    acc[a + 4 * stride] = fmax(acc[a + 4 * stride], abs(e))
    if k > 0:
        dt = t - t_prev
        acc[a] += 0.5 * dt * (abs(e) + abs(ep))
        acc[a + stride] += 0.5 * dt * (e * e + ep * ep)
        acc[a + 2 * stride] += 0.5 * dt * (t * abs(e) + t_prev * abs(ep))
    acc[base + (_A_EPREV + m) * stride] = e


@jit_inline
def metrics_add(acc, base, stride, k, t, e_x, e_y, e_th, pos_err, u_r, u_l, u_max,
                 limited, phase, late_after, capture):
    """Add logged sample ``k`` (time ``t`` [s], payload phase ``phase``: 0 before the first
    landing) to a run's running sums, the N_ACC values ``acc[base + j * stride]`` (rows
    ``_A_*``). ``e_*`` are the true-pose errors, ``u_*`` the applied (saturated) inputs.
    Branch-free where it matters, so that a loop over runs vectorises."""
    t_prev = acc[base + _A_TPREV * stride]
    _error_add(acc, base, stride, 0, k, e_x, t, t_prev)
    _error_add(acc, base, stride, 1, k, e_y, t, t_prev)
    _error_add(acc, base, stride, 2, k, e_th, t, t_prev)
    late = acc[base + _A_LATE * stride]
    acc[base + _A_LATE * stride] = pos_err if (t >= late_after - 1e-9 and pos_err > late) else late
    outside = pos_err >= capture
    last_out = acc[base + _A_OUT * stride]
    acc[base + _A_OUT * stride] = float(k) if outside else last_out
    acc[base + _A_SAT * stride] += 1.0 if fmax(abs(u_r), abs(u_l)) >= u_max * (1.0 - 1e-9) else 0.0
    acc[base + _A_LIM * stride] += limited
    if k > 0:
        acc[base + _A_TV * stride] += (abs(u_r - acc[base + _A_UPREV * stride])
                                       + abs(u_l - acc[base + (_A_UPREV + 1) * stride]))
    acc[base + _A_UPREV * stride] = u_r
    acc[base + (_A_UPREV + 1) * stride] = u_l
    for j in range(MAX_LANDINGS):
        here = phase == j + 1.0
        a = base + (_A_WIN + 2 * j) * stride
        top = acc[a]
        acc[a] = pos_err if (here and pos_err > top) else top
        last = acc[a + stride]
        acc[a + stride] = float(k) if (here and outside) else last
    acc[base + _A_TPREV * stride] = t


@jit
def metrics_finish(acc, base, stride, n, period, dc, tot, tbase, tstride, landing, out):
    """:data:`METRIC_KEYS` of a completed run of ``n`` samples into ``out``; NaN for none.
    ``tot[tbase + j * tstride]``: the run's totals at its last sample (:data:`TOTAL_LABELS`,
    taken over every integrator step: the peaks, RMS and energies are the plant's, not the
    samples'); ``landing``: the control step of each payload phase (``landing[0] = 0``;
    unused entries > n)."""
    for m in range(3):      # e_x, e_y, e_theta: IAE, ISE, ITAE, RMS, max (METRIC_KEYS' first 15, as ERR)
        for j in range(3):
            out[5 * m + j] = acc[base + (5 * m + j) * stride]
        out[5 * m + 3] = math.sqrt(acc[base + (5 * m + 3) * stride] / n)
        out[5 * m + 4] = acc[base + (5 * m + 4) * stride]
    late = acc[base + _A_LATE * stride]
    out[_M_LATE] = late if late >= 0.0 else math.nan
    last_out = int(acc[base + _A_OUT * stride])
    out[_M_CAPTURE] = math.nan if last_out == n - 1 else (last_out + 1) * period
    span = (n - 1) * period
    inv_span = 1.0 / span if span > 0.0 else math.nan
    for j in range(2):      # τ_R, τ_L then i_R, i_L: the peak, then the RMS over the run's span
        out[_M_TAU + 2 * j] = tot[tbase + (_T_TAU_PEAK + j) * tstride]
        out[_M_TAU + 2 * j + 1] = math.sqrt(tot[tbase + (_T_TAU_SQ + j) * tstride] * inv_span)
        out[_M_I + 2 * j] = tot[tbase + (_T_I_PEAK + j) * tstride] if dc else math.nan
        out[_M_I + 2 * j + 1] = math.sqrt(tot[tbase + (_T_I_SQ + j) * tstride] * inv_span) if dc else math.nan
    energy = tot[tbase + _T_ENERGY * tstride]
    out[_M_ENERGY] = energy if dc else math.nan
    out[_M_SAT] = acc[base + _A_SAT * stride] / n
    out[_M_COPPER] = tot[tbase + _T_COPPER * tstride] if dc else math.nan
    out[_M_LIM] = acc[base + _A_LIM * stride] / n
    out[_M_TV] = 0.5 * acc[base + _A_TV * stride] / span if span > 0.0 else math.nan
    supply = tot[tbase + _T_SUPPLY * tstride]
    brake = tot[tbase + _T_BRAKE * tstride]
    out[_M_GEAR] = tot[tbase + _T_GEAR * tstride] if dc else math.nan
    out[_M_FRICTION] = tot[tbase + _T_FRICTION * tstride]
    out[_M_SUPPLY] = supply if dc else math.nan
    out[_M_BRAKE] = brake if dc else math.nan
    out[_M_SOURCE] = energy + supply + brake if dc else math.nan
    for j in range(MAX_LANDINGS):
        out[_M_WIN + 2 * j] = math.nan
        out[_M_WIN + 1 + 2 * j] = math.nan
        if j + 1 < landing.shape[0] and landing[j + 1] < n:
            first = landing[j + 1]
            end = min(n, landing[j + 2]) if j + 2 < landing.shape[0] else n
            out[_M_WIN + 2 * j] = acc[base + (_A_WIN + 2 * j) * stride]
            last = int(acc[base + (_A_WIN + 2 * j + 1) * stride])
            if last < first:
                out[_M_WIN + 1 + 2 * j] = 0.0
            elif last < end - 1:
                out[_M_WIN + 1 + 2 * j] = (last + 1 - first) * period
    for j in range(out.shape[0]):
        if not math.isfinite(out[j]):
            out[j] = math.nan


@jit_inline
def position_error(x_r, y_r, x, y):
    """``|(x_r − x, y_r − y)|`` [m] (``sqrt``, not ``hypot``: it vectorises)."""
    dx = x_r - x
    dy = y_r - y
    return math.sqrt(dx * dx + dy * dy)


@njit(cache=True, error_model="numpy")
def series_metrics(n, period, e_x, e_y, e_th, pe, u_r, u_l, limited, dc, totals, u_max, late_after, capture,
                   landing, out):
    """:data:`METRIC_KEYS` of ``n`` logged samples (one per ``period`` [s]) into ``out``:
    the true-pose errors, the position error, the applied (saturated) inputs, the
    command-limited flags; ``totals``: the run's totals at sample ``n − 1``
    (:data:`TOTAL_LABELS`); ``landing``: the control step of each payload phase
    (``landing[0] = 0``)."""
    acc = np.empty(N_ACC)
    metrics_reset(acc, 0, 1)
    phase = 0
    for k in range(n):
        while phase + 1 < landing.shape[0] and k >= landing[phase + 1]:
            phase += 1
        metrics_add(acc, 0, 1, k, k * period, e_x[k], e_y[k], e_th[k], pe[k], u_r[k], u_l[k],
                     u_max, limited[k], float(phase), late_after, capture)
    metrics_finish(acc, 0, 1, n, period, dc, totals, 0, 1, landing, out)
