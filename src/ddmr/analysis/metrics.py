"""Tracking metrics of one run.

Integrals of the errors use the trapezoidal rule over the logged samples (one per control
period). The errors are those of the TRUE pose (what the robot did), not of the measured
pose the controller saw (logged as ``e_x_measured``, …). The energies, the
squared torques and currents are states of the plant's ODE, integrated with the motion over
every hold interval of the input, and the peaks are taken after every integrator step
(:mod:`ddmr.model.plant`), so they are exact to the integrator's accuracy even when the
voltage is held while the current moves (at 50 Hz the current settles within a period).

Each metric is defined once, in :mod:`ddmr.sim.streaming`, as running sums that the batch
engine adds as the runs go; :func:`run_metrics` reduces a single run's log with the same
functions. ``tests/analysis/test_metrics.py`` checks them against closed forms and an
independent numpy recomputation.
"""

from __future__ import annotations

import math

import numpy as np

from ..sim.metric_defs import METRIC_UNITS  # noqa: F401 (declared with the metrics; re-exported)
from ..sim.result import SimResult
from ..sim.windows import CAPTURE_RADIUS_M, LATE_AFTER_S, MAX_LANDINGS, MetricSettings  # noqa: F401

ERROR_SIGNALS = {"e_x": "m", "e_y": "m", "e_theta": "rad"}


def capture_time_s(t_s, position_error_m, radius_m: float = CAPTURE_RADIUS_M) -> float | None:
    """The time after which the position error stays below ``radius_m``; ``None`` if never.

    >>> capture_time_s(np.array([0., 1., 2., 3.]), np.array([0.2, 0.01, 0.2, 0.01]))
    3.0
    """
    outside = np.flatnonzero(np.asarray(position_error_m) >= radius_m)
    if outside.size == 0:
        return float(t_s[0])
    last = outside[-1]
    return None if last == len(t_s) - 1 else float(t_s[last + 1])


def landing_windows(n: int, landing_steps) -> list[tuple[int, int]]:
    """``[(first, end), …]``: the samples from each landing to the next one (or the end), for
    the first :data:`MAX_LANDINGS` landings that happen within the ``n`` samples."""
    steps = list(landing_steps)
    out = []
    for j, k in enumerate(steps[:MAX_LANDINGS]):
        if k < n:
            out.append((int(k), int(min(n, steps[j + 1] if j + 1 < len(steps) else n))))
    return out


def run_metrics(result: SimResult, settings: MetricSettings = MetricSettings()) -> dict[str, float | None]:
    """Metrics of one run (``None`` where a metric does not exist or is not finite),
    computed by the very functions the batch engine runs (:mod:`ddmr.sim.streaming`).

    For each of ``e_x, e_y, e_θ`` (robot frame, Eq 20, of the true pose): ``IAE = ∫|e|dt``,
    ``ISE = ∫e²dt``, ``ITAE = ∫t|e|dt``, ``RMS``, ``max |e|``. Then
    ``max_position_error_late_m`` (after ``settings.late_after_s``); ``capture_time_s``
    (position error below ``settings.capture_radius_m`` from then on; ``None`` if never);
    peak and RMS wheel torque [N m] and armature current [A], over every integrator step
    (the RMS over the run's span); ``electrical_energy_j``, the net energy into the motor
    terminals ``∫ Σ u_j i_j dt`` (energy fed back counts negative), ``copper_loss_j``
    ``∫ Σ R_a i_j² dt``, ``gear_loss_j``, ``friction_loss_j``, ``supply_loss_j`` (in the
    supply's internal resistance), ``brake_energy_j`` (dissipated by a driver without
    regeneration) and ``supply_energy_j``, drawn from the source (the sum of the electrical
    energy, the supply loss and the brake energy) (``None`` for ideal drives); the fractions of samples at the
    supply (or torque) limit and in the command limiter; ``control_total_variation_v_per_s``,
    ``Σ_k |u_j[k] − u_j[k−1]|`` per wheel per second of run (how much the input chatters;
    V/s, or N m/s for torque drives). For each payload landing ``p`` (up to
    :data:`MAX_LANDINGS`), over the samples from it to the next landing or the end:
    ``payload{p}_max_position_error_m`` and ``payload{p}_recovery_time_s``, the time from
    the landing until the error stays below the capture radius (0 if it never left it,
    ``None`` if it had not come back by the window's end).

    A run that diverged gets the metrics of its samples before the divergence, and no
    late-window, capture or payload metrics (it captured nothing).
    """
    from ..sim.streaming import METRIC_KEYS, series_metrics
    t = result.t_s
    n = len(t) if result.ok else len(t) - 1           # the last row of a diverged run is the blow-up
    if n < 1:
        return {key: None for key in METRIC_KEYS}
    sig = result.signals

    def col(name, fill=0.0):
        # (a writable C-ordered copy: a results directory's arrays are read-only, and each kind of
        # array would compile the metrics again)
        return np.array(sig[name][:n], dtype=float) if name in sig else np.full(n, fill)
    dc = "electrical_energy" in sig and "i_R" in sig
    period = float(t[1] - t[0]) if len(t) > 1 else 1.0
    landing = np.array([0, *result.meta.get("landing_steps", ())], dtype=np.int64)
    from ..model.plant import TOTAL_LABELS
    given = result.meta.get("totals") or {}
    totals = np.array([given.get(name, math.nan) for name in TOTAL_LABELS], dtype=float)
    out = np.full(len(METRIC_KEYS), np.nan)
    series_metrics(n, period, col("e_x"), col("e_y"), col("e_theta"), col("position_error"), col("u_R"), col("u_L"),
                   col("command_limited"), dc, totals, float(result.meta["plant"].input_limit),
                   float(settings.late_after_s), float(settings.capture_radius_m), landing, out)
    metrics = {key: (None if not math.isfinite(v) else float(v)) for key, v in zip(METRIC_KEYS, out)}
    # the window metrics of the landings the run reached (none for a run that diverged)
    landed = len(landing_windows(n, landing[1:])) if result.ok else 0
    metrics = {k: v for k, v in metrics.items()
               if not (k.startswith("payload") and int(k[7:k.index("_")]) > landed)}
    if not result.ok:
        metrics["max_position_error_late_m"] = metrics["capture_time_s"] = None
    if n < 2:
        metrics["control_total_variation_v_per_s"] = None
    return metrics
