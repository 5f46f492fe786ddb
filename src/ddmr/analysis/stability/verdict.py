"""`ddmr analyze`: the verdict, the largest stable period, the figures and the summary (see
:mod:`ddmr.analysis.stability`)."""

from __future__ import annotations

import math

import numpy as np

from .linear import AnalysisError, MARGINAL, channel_radius, linearise, spectral_radius
from .margins import frequency_response, gain_range, loop_transfer, margins, pieces


def verdict(rho: float) -> str:
    return "marginal" if abs(rho - 1.0) <= MARGINAL else ("stable" if rho < 1.0 else "unstable")


def check_analysable(spec) -> None:
    """:class:`AnalysisError` for what cannot be linearised from the compiled laws."""
    law = spec.controller.kinematic
    if law.single_run_only:
        raise AnalysisError(f"controller.tracking: {law.name!r} plans in Python between the compiled segments; "
                            "ddmr analyze linearises the compiled laws: choose another tracking law")


def largest_stable_period(spec, speed_m_s: float, *, plant=None, rel_tol: float = 1e-3,
                          shortest_s: float = 1e-6) -> dict:
    """The control period at which the loop turns unstable, searched from the scenario's
    (doubling while stable, halving while unstable, then bisection to ``rel_tol``), within
    the controller's own bound: a sampled filter needs a period at most its time constant
    (``TrackingController.sample_period_limit_s``). Returns ``largest_stable_period_s``
    (``None``: unstable down to ``shortest_s``), ``bound_s`` and ``limited_by``
    (``"stability"``, ``"filter"`` (stable up to the filter's bound) or ``"unstable"``)."""
    T0 = float(spec.sim_kwargs["control_period_s"])
    bound, field = spec.controller.sample_period_limit_s(named=True)
    cap = min(bound, 1.0)

    def rho(T):
        return spectral_radius(linearise(spec, speed_m_s=speed_m_s, period_s=T, plant=plant))
    stable = rho(T0) < 1.0 - MARGINAL
    lo = hi = T0
    if stable:
        while hi < cap:
            hi = min(2.0 * hi, cap)
            if rho(hi) >= 1.0 - MARGINAL:
                break
            lo = hi
        else:
            return dict(largest_stable_period_s=lo, bound_s=bound, bound_field=field, limited_by="filter")
    else:
        while lo > shortest_s:
            lo = max(0.5 * lo, shortest_s)
            if rho(lo) < 1.0 - MARGINAL:
                break
            hi = lo
        else:
            return dict(largest_stable_period_s=None, bound_s=bound, bound_field=field, limited_by="unstable")
    while hi - lo > rel_tol * lo:
        mid = 0.5 * (lo + hi)
        if rho(mid) < 1.0 - MARGINAL:
            lo = mid
        else:
            hi = mid
    return dict(largest_stable_period_s=lo, bound_s=bound, bound_field=field, limited_by="stability")


def default_speed(spec) -> float:
    """The reference's largest speed over the run [m/s] (1 m/s if it never moves)."""
    t = np.linspace(0.0, float(spec.sim_kwargs["duration_s"]), 2001)
    try:
        v = float(np.max(np.abs(spec.trajectory.sample(t)[:, 3])))
    except ValueError:
        v = 0.0
    return v if v > 0.0 else 1.0


def analyze(spec, *, speed_m_s: float | None = None, search_period: bool = True) -> dict:
    """``ddmr analyze`` of a :class:`ddmr.scenario.RunSpec`: for the plant of each payload
    phase, the closed loop's poles, its spectral radius overall and per channel (with the
    tracking law, and of the velocity loops alone), the margins of each velocity loop and
    the largest stable control period. A JSON-ready dict."""
    from ...scenario.checks import plant_phases
    check_analysable(spec)
    v = default_speed(spec) if speed_m_s is None else float(speed_m_s)
    if not (math.isfinite(v) and v > 0.0):
        raise AnalysisError(f"--speed: must be a finite speed > 0 [m/s], got {speed_m_s!r}")
    T = float(spec.sim_kwargs["control_period_s"])
    ideal = spec.plant.is_velocity
    phases = []
    for k, plant in enumerate(plant_phases(spec.plant, spec.disturbances.payloads)):
        m = linearise(spec, speed_m_s=v, plant=plant)
        rho = spectral_radius(m)
        entry = dict(phase=k, mass_kg=plant.robot.total_mass_kg, spectral_radius=rho, verdict=verdict(rho),
                     saturated=m.saturated,
                     channels={c: spectral_radius(m, c) for c in ("v", "omega")},
                     poles=[[float(p.real), float(p.imag), c] for p, c in zip(m.poles, m.channels)],
                     states=m.labels)
        if not ideal:
            inner = pieces(spec, m, plant=plant, outer=False)
            outer = pieces(spec, m, plant=plant)
            entry["assembled_error"] = outer.assembled_error
            entry["velocity_loops"] = {}
            for c in ("v", "omega"):
                L = loop_transfer(inner, c, T)
                g = gain_range(inner, c)
                fr = margins(L)
                # the gain margin from the exact stable range of the loop gain (for an unstable
                # loop below 1: the factor the gain must fall by); the crossovers from L(e^jωT)
                entry["velocity_loops"][c] = dict(
                    fr, gain_margin=g["high"], gain_margin_db=_db(g["high"]), lower_gain_margin=g["low"],
                    spectral_radius=channel_radius(inner, c), stable=g["stable_at_1"])
        if search_period:
            entry["period"] = largest_stable_period(spec, v, plant=plant)
        phases.append(entry)
    worst = max(phases, key=lambda e: e["spectral_radius"])
    delay = int(spec.disturbances.timing(T, spec.plant.actuator.transport_delay_s)[0])   # (the actuator's too)
    return dict(speed_m_s=v, control_period_s=T, delay_samples=delay,
                mode_simulated=spec.sim_kwargs["mode"], controller=spec.controller.label,
                spectral_radius=worst["spectral_radius"], verdict=worst["verdict"], phases=phases)


def _db(k: float) -> float:
    return 20.0 * math.log10(k) if k > 0 and math.isfinite(k) else (math.inf if k == math.inf else math.nan)


def bode_figure(spec, a: dict, path, *, speed_m_s: float | None = None):
    """``L(e^{jωT})`` of the v and ω velocity loops (gain [dB] and phase [deg]) of each payload
    phase, with their crossovers; written to ``path`` (PNG)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from ...scenario.checks import plant_phases
    T = a["control_period_s"]
    w = np.logspace(math.log10(math.pi / T) - 4, math.log10(math.pi / T), 800)
    fig, axes = plt.subplots(2, 2, figsize=(11.0, 6.4), sharex=True)
    for k, plant in enumerate(plant_phases(spec.plant, spec.disturbances.payloads)):
        m = linearise(spec, speed_m_s=a["speed_m_s"], plant=plant)
        inner = pieces(spec, m, plant=plant, outer=False)
        for col, c in enumerate(("v", "omega")):
            Lw = frequency_response(loop_transfer(inner, c, T), w)
            ls = "-" if k == 0 else "--"
            lab = f"{plant.robot.total_mass_kg:g} kg"
            axes[0, col].semilogx(w, 20 * np.log10(np.abs(Lw)), ls, label=lab)
            axes[1, col].semilogx(w, np.degrees(np.unwrap(np.angle(Lw))), ls, label=lab)
            mg = a["phases"][k]["velocity_loops"][c]
            if k == 0:
                axes[0, col].set_title(f"{'v' if c == 'v' else 'ω'} loop: gain margin {_fmt_k(mg['gain_margin'])}, "
                                       f"phase margin {mg['phase_margin_deg']:.3g}° ({lab})", fontsize=9)
    for col in range(2):
        axes[0, col].axhline(0.0, color="k", lw=0.6)
        axes[1, col].axhline(-180.0, color="k", lw=0.6)
        axes[0, col].set_ylabel("|L| [dB]")
        axes[1, col].set_ylabel("phase of L [deg]")
        axes[1, col].set_xlabel("ω [rad/s] (up to the Nyquist frequency π/T)")
        for ax in axes[:, col]:
            ax.grid(True, which="both", alpha=0.3)
        axes[0, col].legend(fontsize=8)
    fig.suptitle(f"Velocity loops broken at the plant input, the other closed: {a['controller']}, "
                 f"T = {1e3 * T:g} ms, straight line at {a['speed_m_s']:.3g} m/s", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def poles_figure(a: dict, path):
    """The closed loop's poles in the z-plane (the unit circle: stability), per channel."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8.4, 6.0))
    t = np.linspace(0, 2 * math.pi, 400)
    ax.plot(np.cos(t), np.sin(t), "k", lw=0.8, label="unit circle")
    marks = {"v": ("o", "tab:blue"), "omega": ("x", "tab:red"), "controller": ("s", "tab:gray"),
             "coupled": ("d", "tab:purple")}
    for k, ph in enumerate(a["phases"]):
        for c, (mk, col) in marks.items():
            pts = np.array([(re, im) for re, im, cc in ph["poles"] if cc == c]).reshape(-1, 2)
            if pts.size:
                ax.scatter(pts[:, 0], pts[:, 1], marker=mk, color=col, alpha=1.0 if k == 0 else 0.45,
                           label=f"{'ω' if c == 'omega' else c} channel, {ph['mass_kg']:g} kg")
    ax.set_aspect("equal")
    ax.set_xlabel("Re z")
    ax.set_ylabel("Im z")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    ax.set_title(f"Closed-loop poles, {a['controller']} at T = {1e3 * a['control_period_s']:g} ms:\n"
                 f"spectral radius {a['spectral_radius']:.4g} ({a['verdict']})", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fmt_k(k: float) -> str:
    if not math.isfinite(k):
        return "∞" if k == math.inf else "–"
    return f"{k:.3g} ({_db(k):+.3g} dB)"


def summary_lines(a: dict) -> list[str]:
    """The analysis in words, one line per payload phase and loop."""
    out = [f"linearised about a straight line at {a['speed_m_s']:.4g} m/s; {a['controller']} sampled every "
           f"{1e3 * a['control_period_s']:g} ms"
           + (f", {a['delay_samples']} samples of delay" if a["delay_samples"] else "")
           + ("" if a["mode_simulated"] == "sampled" else " (the scenario simulates a continuous-time "
              "controller; this is the loop as a sampled one)")]
    for ph in a["phases"]:
        head = f"{ph['mass_kg']:g} kg: spectral radius {ph['spectral_radius']:.4g} ({ph['verdict']})"
        ch = ph["channels"]
        head += f"; v channel {ch['v']:.4g}, ω channel {ch['omega']:.4g}"
        if ph["saturated"]:
            head += "; the equilibrium's input is at its limit: the linearisation does not hold there"
        out.append(head)
        for c, lp in (ph.get("velocity_loops") or {}).items():
            name = "v" if c == "v" else "ω"
            low = f", below {_fmt_k(lp['lower_gain_margin'])}" if lp["lower_gain_margin"] > 0 else ""
            pm = (f"phase margin {lp['phase_margin_deg']:.3g}° at {lp['gain_crossover_rad_s']:.4g} rad/s"
                  if math.isfinite(lp["phase_margin_deg"]) else "no gain crossover (|L| < 1 or > 1 throughout)")
            out.append(f"  {name} loop alone: spectral radius {lp['spectral_radius']:.4g} "
                       f"({'stable' if lp['stable'] else 'unstable'}); gain margin {_fmt_k(lp['gain_margin'])}"
                       f"{low}; {pm}")
        per = ph.get("period")
        if per:
            if per["limited_by"] == "unstable":
                out.append("  unstable at every control period down to 1 µs")
            elif per["limited_by"] == "filter":
                out.append(f"  stable up to the sampled filters' own bound, {1e3 * per['bound_s']:.4g} ms "
                           f"({per['bound_field']})")
            else:
                out.append(f"  largest stable control period: {1e3 * per['largest_stable_period_s']:.4g} ms")
    return out
