"""The report's scenario table: each run's robot, actuator, trajectory, controller and its
gains, disturbances and simulation settings, in words and the paper's symbols."""

from __future__ import annotations

import json


def _g(v) -> str:
    if isinstance(v, bool):
        return "on" if v else "off"
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_g(x) for x in v) + "]"
    return str(v)


def _kv(d: dict, skip=()) -> str:
    return ", ".join(f"{k} {_g(v)}" for k, v in d.items() if k not in skip and not isinstance(v, dict))


# the paper's symbols and units for the robot and motor keys
_ROBOT = {"chassis_mass_kg": ("m_c", "kg"), "wheel_mass_kg": ("m_w", "kg"), "chassis_inertia_kgm2": ("I_c", "kg m²"),
          "wheel_inertia_axle_kgm2": ("I_w", "kg m²"), "wheel_inertia_diameter_kgm2": ("I_m", "kg m²"),
          "wheel_radius_m": ("R", "m"), "half_track_m": ("L", "m"), "com_offset_m": ("d", "m")}
_MOTORS = {"armature_resistance_ohm": ("R_a", "Ω"), "armature_inductance_h": ("L_a", "H"),
           "torque_constant_nm_a": ("K_t", "N m/A"), "back_emf_constant_v_s_rad": ("K_b", "V s/rad"),
           "gear_ratio": ("N", ""), "supply_voltage_v": ("U_max", "V"), "gear_efficiency": ("η", ""),
           "viscous_friction_nm_s_rad": ("b", "N m s/rad"), "rotor_inertia_kgm2": ("J_m", "kg m²")}


def _symbols(d: dict, table: dict) -> str:
    return ", ".join(f"{table[k][0]} = {_g(v)}{(' ' + table[k][1]) if table[k][1] else ''}" if k in table
                     else f"{k} {_g(v)}" for k, v in d.items())


def _plugin(loop: str, meta: dict, key: str = "plugin") -> dict | None:
    """What a run's ``metadata.json`` stores of the user's loop (or, with ``key =
    "tracking_plugin"``, tracking law) ``loop`` that ran (title, parameters; ``ddmr run``
    writes it), or, for a run drawn in the process that ran it (``ddmr compare``), the same
    of the part that process imported. Never imports it."""
    from ...control.user import loaded_info
    info = meta.get(key)
    if isinstance(info, dict) and info.get("spec") == loop and isinstance(info.get("name"), str):
        return info
    return loaded_info(loop)


def _plugin_gains(gains: dict, info: dict) -> str:
    """A user's loop's section as its declarations name it: ``symbol = value unit``."""
    params = info.get("parameters") if isinstance(info.get("parameters"), dict) else {}
    parts = []
    for k, v in gains.items():
        d = params.get(k) if isinstance(params.get(k), dict) else {}
        symbol = d.get("symbol") if isinstance(d.get("symbol"), str) and d.get("symbol") else k
        unit = d.get("unit") if isinstance(d.get("unit"), str) and d.get("unit") not in ("", "-") else ""
        if not isinstance(v, dict):
            parts.append(f"{symbol} = {_g(v)}{' ' + unit if unit else ''}")
    return ", ".join(parts)


def _controller(s: dict, meta: dict | None = None) -> tuple[str, str, str]:
    """(``"TRACKING + LOOP"``, the tracking law's gains, the velocity loop's gains)."""
    from ...control.protocol import REGISTRY, TRACKING_REGISTRY, loop_title
    c = s.get("controller", {})
    loop = c.get("velocity_loop", "pid")
    track = c.get("tracking", "kbbc")
    law = TRACKING_REGISTRY.get(track)
    law_key = law.section_key() if law is not None else "kinematic"
    track_title, law_text = loop_title(track), None
    if ":" in track:                # a user's tracking law: what the run stored of it
        tinfo = _plugin(track, meta or {}, "tracking_plugin")
        if tinfo is not None:
            law_key = tinfo["name"]
            track_title = tinfo["title"] if isinstance(tinfo.get("title"), str) and tinfo.get("title") else track_title
            gains = c.get(law_key) if isinstance(c.get(law_key), dict) else {}
            law_text = _plugin_gains(gains, tinfo)
    law_text = _kv(c.get(law_key, {})) if law_text is None else law_text
    title = loop_title(loop)
    if ":" in loop:                 # a user's FILE.py:CLASS: its section is the one that is not ddmr's
        ddmrs = {"velocity_loop", "tracking", law_key, *(t.section_key() for t in TRACKING_REGISTRY.values())}
        own = [k for k in c if k not in ddmrs and not getattr(REGISTRY.get(k), "builtin", False)]
        gains = c[own[0]] if own and isinstance(c[own[0]], dict) else {}
        info = _plugin(loop, meta or {})
        if info is not None:
            title = info["title"] if isinstance(info.get("title"), str) and info.get("title") else title
            return f"{track_title} + {title}", law_text, _plugin_gains(gains, info)
    else:
        gains = c.get(loop, {})
    text = _kv(gains)
    if loop == "pid" and gains.get("angular"):
        text += "; ω channel: " + _kv(gains["angular"])
    return f"{track_title} + {title}", law_text, text


def _disturbances(s: dict) -> str:
    d = s.get("disturbances", {})
    parts = [f"{p['mass_kg']:g} kg payload at {p['time_s']:g} s"
             + (f" ({p['offset_m']:g} m ahead of the CoM)" if p.get("offset_m") else "")
             for p in d.get("payload", [])]
    mismatch = {k: v for k, v in d.get("mismatch", {}).items() if v != 1.0}
    if mismatch:
        parts.append("plant/model mismatch: " + ", ".join(f"{k} ×{v:g}" for k, v in mismatch.items()))
    noise = {k: v for k, v in d.get("noise", {}).items() if k != "seed" and v}
    if noise:
        parts.append("noise std: " + _kv(noise))
    if d.get("encoder"):
        parts.append(f"encoders {d['encoder']['counts_per_rev']} counts/rev")
    if d.get("control_delay_samples"):
        parts.append(f"{d['control_delay_samples']} sample(s) of control delay")
    if d.get("control_delay_s"):
        parts.append(f"{1e3 * d['control_delay_s']:g} ms of actuation delay")
    if d.get("measurement_delay_s"):
        parts.append(f"{1e3 * d['measurement_delay_s']:g} ms of measurement delay")
    if d.get("limits"):
        parts.append("command limits: " + json.dumps(d["limits"], separators=(", ", ": ")))
    return "; ".join(parts) or "none"


def scenario_rows(runs) -> list[tuple[str, list[str]]]:
    """(row label, one cell per run) of the scenario table."""
    rows = {"status": [], "robot": [], "actuator": [], "trajectory": [], "controller": [],
            "tracking-law gains": [], "velocity-loop gains": [], "disturbances": [], "simulation": [],
            "warnings": []}
    for r in runs:
        s = r.scenario
        status = r.meta.get("status", r.metrics.get("status", "?"))
        rows["status"].append(status + (f": {r.meta['reason']}" if r.meta.get("reason") else ""))
        rows["robot"].append(_symbols(s.get("robot", {}), _ROBOT))
        act = s.get("actuator", {})
        rows["actuator"].append(("DC motors: " + _symbols(s.get("motors", {}), _MOTORS) if act.get("kind", "dc") == "dc"
                                 else f"ideal torque drives, limit {act.get('torque_limit_nm', '?')} N m")
                                + _provenance(r.meta))
        traj = s.get("trajectory", {})
        rows["trajectory"].append(f"{traj.get('kind', '?')}: " + _kv(traj, skip=("kind", "points_m"))
                                  + (f", {len(traj['points_m'])} waypoints" if "points_m" in traj else ""))
        name, law_gains, gains = _controller(s, r.meta)
        rows["controller"].append(name)
        rows["tracking-law gains"].append(law_gains)
        rows["velocity-loop gains"].append(gains)
        rows["disturbances"].append(_disturbances(s))
        sim = s.get("simulation", {})
        rows["simulation"].append(
            f"{sim.get('mode', '?')} controller, {sim.get('duration_s', 0):g} s, control period "
            f"{1e3 * sim.get('control_period_s', 0):g} ms, {sim.get('integrator', '?')} × "
            f"{_substeps(sim, r.meta)} substeps, initial pose {_g(sim.get('initial_pose', []))}, seed {sim.get('seed', 0)}")
        warnings = r.meta.get("warnings") or []
        rows["warnings"].append(" ".join(f"({i}) {w}." for i, w in enumerate(warnings, 1)) if warnings else "none")
    return list(rows.items())


def _substeps(sim: dict, meta) -> str:
    """``4``, or ``auto (4)`` where the scenario left the count to ddmr."""
    used = meta.get("substeps_used")
    if sim.get("substeps") == "auto":
        return f"auto ({used})" if used is not None else "auto"
    return str(sim.get("substeps", "?"))


def _provenance(meta) -> str:
    """Which actuator parameters the run's scenario did not set (ddmr's defaults, assumed),
    and the real plant's mismatch factors, from ``metadata.json``."""
    prov = meta.get("actuator_parameters")
    if not isinstance(prov, dict):
        return ""
    table = {**_MOTORS, "torque_limit_nm": ("τ_max", "N m")}
    assumed = [table.get(k, (k,))[0] for k in prov.get("assumed", []) if isinstance(k, str)]
    text = f"; ASSUMED (not set, ddmr's defaults): {', '.join(assumed)}" if assumed else "; all set in the scenario"
    mismatch = prov.get("mismatch") or {}
    if isinstance(mismatch, dict) and mismatch:
        text += "; real plant " + ", ".join(f"{table.get(k, (k,))[0]} ×{_g(v)}" for k, v in mismatch.items())
    return text
