"""Tracking metrics of one run.

Integrals use the trapezoidal rule over the logged samples (one per control period).
"""

from __future__ import annotations

import math

import numpy as np

from ..sim.result import SimResult

CAPTURE_RADIUS_M = 0.05
ERROR_SIGNALS = {"e_x": "m", "e_y": "m", "e_theta": "rad"}


def _trapz(y, t) -> float:
    return float(np.trapezoid(y, t)) if len(t) > 1 else 0.0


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


def run_metrics(result: SimResult, *, after_s: float = 10.0) -> dict[str, float | None]:
    """Metrics of one run.

    For each of ``e_x, e_y, e_θ`` (robot frame, Eq 20): ``IAE = ∫|e|dt``, ``ISE = ∫e²dt``,
    ``ITAE = ∫t|e|dt``, ``RMS``, ``max |e|``. Then ``max_position_error_after_10s_m``;
    ``capture_time_s`` (position error below 5 cm from then on; ``None`` if never); peak
    and RMS wheel torque [N m]; electrical energy drawn ``∫ Σ u_j i_j dt`` [J] (net: energy
    fed back by the motors counts negative; ``None`` for ideal-torque drives).
    """
    t = result.t_s
    out: dict[str, float | None] = {}
    for name in ERROR_SIGNALS:
        e = result[name]
        out[f"{name}_iae"] = _trapz(np.abs(e), t)
        out[f"{name}_ise"] = _trapz(e * e, t)
        out[f"{name}_itae"] = _trapz(t * np.abs(e), t)
        out[f"{name}_rms"] = float(np.sqrt(np.mean(e * e)))
        out[f"{name}_max"] = float(np.max(np.abs(e)))
    pe = result["position_error"]
    late = t >= after_s - 1e-9
    out["max_position_error_after_10s_m"] = float(np.nanmax(pe[late])) if late.any() and result.ok else None
    # a run cut short by divergence has not captured anything, whatever its last samples say
    out["capture_time_s"] = capture_time_s(t, pe) if result.ok else None
    for wheel in ("R", "L"):
        tau = result[f"tau_{wheel}"]
        out[f"tau_{wheel}_peak_nm"] = float(np.max(np.abs(tau)))
        out[f"tau_{wheel}_rms_nm"] = float(np.sqrt(np.mean(tau * tau)))
    out["electrical_energy_j"] = _trapz(result["power"], t) if "power" in result.signals else None
    out["supply_saturated_fraction"] = float(np.mean(
        np.maximum(np.abs(result["u_R"]), np.abs(result["u_L"]))
        >= result.meta["plant"].input_limit * (1 - 1e-9)))
    for key, value in out.items():
        if value is not None and not math.isfinite(value):
            out[key] = None
    return out


def _error_units() -> dict[str, str]:
    units = {}
    for name, u in ERROR_SIGNALS.items():
        units.update({f"{name}_iae": f"{u} s", f"{name}_ise": f"{u}^2 s", f"{name}_itae": f"{u} s^2",
                      f"{name}_rms": u, f"{name}_max": u})
    return units


METRIC_UNITS = {
    **_error_units(), "max_position_error_after_10s_m": "m", "capture_time_s": "s",
    "tau_R_peak_nm": "N m", "tau_R_rms_nm": "N m", "tau_L_peak_nm": "N m", "tau_L_rms_nm": "N m",
    "electrical_energy_j": "J", "supply_saturated_fraction": "-",
}
