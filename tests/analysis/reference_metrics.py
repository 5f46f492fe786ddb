"""An independent recomputation of every metric of a run, in numpy (ddmr's own definition,
:mod:`ddmr.sim.streaming`, runs in numba loops): the metrics as ddmr computed them before
the streaming definition became the only one (issue 11), kept here as the reference."""

import math

import numpy as np

from ddmr.analysis.metrics import ERROR_SIGNALS, capture_time_s, landing_windows
from ddmr.sim.windows import MetricSettings


def _trapz(y, t) -> float:
    return float(np.trapezoid(y, t)) if len(t) > 1 else 0.0


def numpy_metrics(result, settings=MetricSettings()) -> dict[str, float | None]:
    """Metrics of one run (``None`` where a metric does not exist or is not finite).

    For each of ``e_x, e_y, e_θ`` (robot frame, Eq 20, of the true pose): ``IAE = ∫|e|dt``,
    ``ISE = ∫e²dt``, ``ITAE = ∫t|e|dt``, ``RMS``, ``max |e|``. Then
    ``max_position_error_late_m`` (after ``settings.late_after_s``); ``capture_time_s``
    (position error below ``settings.capture_radius_m`` from then on; ``None`` if never);
    peak and RMS wheel torque [N m]; ``electrical_energy_j``, the net energy drawn from the
    supply ``∫ Σ u_j i_j dt`` (energy fed back counts negative), and ``copper_loss_j``,
    ``∫ Σ R_a i_j² dt`` (``None`` for ideal-torque drives); the fractions of samples at the
    supply (or torque) limit and in the command limiter; ``control_total_variation_v_per_s``,
    ``Σ_k |u_j[k] − u_j[k−1]|`` per wheel per second of run (how much the input chatters;
    V/s, or N m/s for torque drives). For each payload landing ``p`` (up to
    :data:`MAX_LANDINGS`), over the samples from it to the next landing or the end:
    ``payload{p}_max_position_error_m`` and ``payload{p}_recovery_time_s``, the time from
    the landing until the error stays below the capture radius (0 if it never left it,
    ``None`` if it had not come back by the window's end).
    """
    t = result.t_s
    n = len(t)
    out: dict[str, float | None] = {}
    for name in ERROR_SIGNALS:
        e = result[name]
        out[f"{name}_iae"] = _trapz(np.abs(e), t)
        out[f"{name}_ise"] = _trapz(e * e, t)
        out[f"{name}_itae"] = _trapz(t * np.abs(e), t)
        out[f"{name}_rms"] = float(np.sqrt(np.mean(e * e)))
        out[f"{name}_max"] = float(np.max(np.abs(e)))
    pe = result["position_error"]
    late = t >= settings.late_after_s - 1e-9
    out["max_position_error_late_m"] = float(np.nanmax(pe[late])) if late.any() and result.ok else None
    # a run cut short by divergence has not captured anything, whatever its last samples say
    out["capture_time_s"] = capture_time_s(t, pe, settings.capture_radius_m) if result.ok else None
    for wheel in ("R", "L"):
        tau = result[f"tau_{wheel}"]
        out[f"tau_{wheel}_peak_nm"] = float(np.max(np.abs(tau)))
        out[f"tau_{wheel}_rms_nm"] = float(np.sqrt(np.mean(tau * tau)))
    dc = "electrical_energy" in result.signals and "i_R" in result.signals
    out["electrical_energy_j"] = float(result["electrical_energy"][-1]) if dc else None
    out["copper_loss_j"] = float(result["copper_loss"][-1]) if dc else None
    out["supply_saturated_fraction"] = float(np.mean(
        np.maximum(np.abs(result["u_R"]), np.abs(result["u_L"]))
        >= result.meta["plant"].input_limit * (1 - 1e-9)))
    out["command_limited_fraction"] = (float(np.mean(result["command_limited"]))
                                       if "command_limited" in result.signals else 0.0)
    span = float(t[-1] - t[0]) if n > 1 else 0.0
    variation = float(np.sum(np.abs(np.diff(result["u_R"]))) + np.sum(np.abs(np.diff(result["u_L"]))))
    out["control_total_variation_v_per_s"] = 0.5 * variation / span if span > 0 else None
    if result.ok:
        for p, (first, end) in enumerate(landing_windows(n, result.meta.get("landing_steps", ())), 1):
            w = pe[first:end]
            out[f"payload{p}_max_position_error_m"] = float(np.max(w))
            outside = np.flatnonzero(w >= settings.capture_radius_m)
            out[f"payload{p}_recovery_time_s"] = (
                0.0 if outside.size == 0 else None if first + outside[-1] == end - 1
                else float(t[first + outside[-1] + 1] - t[first]))
    for key, value in out.items():
        if value is not None and not math.isfinite(value):
            out[key] = None
    return out
