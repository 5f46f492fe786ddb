"""The paper's whole study (SPEC §4): four runs, metrics, Figs 4-21 and the claims checked.

Runs: {nominal, payload (1 kg at 5 s)} x {KBBC+PID, KBBC+SMC}, 20 s, from rest at the
origin, on the sine-then-line reference: the shipped scenario files
``ddmr/scenarios/paper_{nominal,payload}_{pid,smc}.toml``. The *main* setting, whose runs go into
``metrics.json`` and the figures, is the continuous-time controller for the paper's
gains (Simulink's continuous blocks, the paper's most likely setting) and the 1 kHz
sampled controller for the tuned gains (they were tuned for it). ``reproduction.md``
shows both settings.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import io
import json
import math
from importlib import resources
from pathlib import Path

import numpy as np

from .. import __version__
from ..control.gains import LOOPS, make_controller
from ..model.params import MOTOR_ASSUMPTION_NOTE, describe_motor
from ..scenario.build import build
from ..scenario.load import load_scenario
from ..scenario.model import Scenario
from ..sim.result import SimResult
from .outputs import output_directory
from .metrics import CAPTURE_RADIUS_M, METRIC_UNITS, run_metrics
from .plots import Drawing, paper_figure_jobs, plot_position_error_settings
from .report import write_report
from .results import PLOT_SIGNALS, make_results, written_run
from .run import write_run

SCENARIOS = ("nominal", "payload")
CONTROL_PERIOD_S = 1e-3
TRANSITION_S = 2.0 * math.pi

ASSUMPTIONS = [
    MOTOR_ASSUMPTION_NOTE,
    "The robot starts at rest at (0, 0, 0) (the paper does not say).",
    "Reference heading is the path tangent atan2(y', x'), not the paper's atan(y/x) (SPEC §2).",
    "The payload lands at the chassis' centre of mass with the robot's velocity (v, omega continuous).",
    "PID: derivative filter 5 ms, back-calculation anti-windup with T_t = sqrt(T_i T_d) (not in the paper).",
    "SMC: torque-level sliding surface sigma = alpha*int(e) + e, torques mapped to voltages by the "
    "nominal motor model; equivalent-control filter tau_f = 5 ms (not in the paper).",
    "Errors e_x, e_y are in the robot frame (paper Eq 20).",
]


@dataclasses.dataclass(frozen=True)
class Setting:
    """How the controller is run: ``mode`` and control period."""

    mode: str
    control_period_s: float = CONTROL_PERIOD_S

    @property
    def label(self) -> str:
        if self.mode == "continuous":
            return "continuous-time controller"
        return f"{1 / self.control_period_s:g} Hz sampled controller"


CONTINUOUS = Setting("continuous")
SAMPLED_1KHZ = Setting("sampled")


def main_setting(gains: str) -> Setting:
    """The setting reported in ``metrics.json``: continuous for the paper's gains, 1 kHz for tuned."""
    return CONTINUOUS if gains == "paper" else SAMPLED_1KHZ


def scenario_path(scenario: str, loop: str):
    """The shipped scenario file of one of the paper's runs."""
    return resources.files("ddmr") / "scenarios" / f"paper_{scenario}_{loop}.toml"


def gain_overrides(loop: str, gains: str) -> list[str]:
    """``--set`` overrides that turn a shipped (paper-gain) scenario into ``gains``;
    the values come from :func:`ddmr.control.gains.make_controller`."""
    if gains == "paper":
        return []
    velocity = make_controller(loop, gains).velocity
    if loop == "pid":
        lin, ang = velocity.linear, velocity.angular
        out = [f"controller.pid.{k}={getattr(lin, k)!r}" for k in ("kp", "ki", "kd")]
        if ang != lin:
            out += [f"controller.pid.angular.{k}={getattr(ang, k)!r}" for k in ("kp", "ki", "kd")]
        return out + [f"controller.pid.derivative_filter_s={velocity.derivative_filter_s!r}"]
    return [f"controller.{loop}.{f.name}={json.dumps(getattr(velocity, f.name))}"
            for f in dataclasses.fields(velocity)]


def load_paper_scenario(scenario: str, loop: str, gains: str = "paper",
                        setting: Setting = CONTINUOUS, extra: tuple[str, ...] = ()) -> Scenario:
    """A shipped paper scenario with the gain set, controller setting and ``extra``
    ``key=value`` overrides applied."""
    path = scenario_path(scenario, loop)
    overrides = [f"simulation.mode={json.dumps(setting.mode)}",
                 f"simulation.control_period_s={setting.control_period_s!r}",
                 *gain_overrides(loop, gains), *extra]
    with resources.as_file(path) as p:
        return load_scenario(p, overrides)


def study_scenarios(gains: str = "paper", setting: Setting = CONTINUOUS) -> dict[tuple[str, str], Scenario]:
    """The four scenarios of the paper's study, keyed by ``(scenario, controller)``."""
    return {(scenario, loop): load_paper_scenario(scenario, loop, gains, setting)
            for scenario in SCENARIOS for loop in LOOPS}


def run_study(gains: str = "paper", setting: Setting = CONTINUOUS) -> dict[tuple[str, str], SimResult]:
    """The four runs of the paper from the shipped scenario files, keyed by ``(scenario, controller)``."""
    return {key: build(s).simulate() for key, s in study_scenarios(gains, setting).items()}


def _window_iae(r: SimResult, t0: float, t1: float) -> float:
    m = (r.t_s >= t0) & (r.t_s <= t1)
    return float(np.trapezoid(r["position_error"][m], r.t_s[m]))


def _rms_after(r: SimResult, t0: float) -> float:
    return float(np.sqrt(np.mean(r["position_error"][r.t_s >= t0] ** 2)))


def _fmt(x, unit: str = "", digits: int = 3) -> str:
    if x is None:
        return "never"
    return f"{x:.{digits}g}{(' ' + unit) if unit else ''}"


def check_claims(runs: dict[tuple[str, str], SimResult], metrics: dict) -> list[dict]:
    """The paper's claims (SPEC §4), each with what the runs show and whether it holds."""
    m = metrics
    claims = []
    ok = all(r.ok for r in runs.values())

    def add(claim, evidence, holds):
        claims.append(dict(claim=claim, evidence=evidence, holds=bool(holds and ok)))

    nom = [m["nominal", c] for c in LOOPS]
    add("Both controllers track the nominal path.",
        "max position error after 10 s: PID {}, SMC {}; capture (< 5 cm for good) at PID {}, SMC {}".format(
            _fmt(nom[0]["max_position_error_late_m"], "m"), _fmt(nom[1]["max_position_error_late_m"], "m"),
            _fmt(nom[0]["capture_time_s"], "s"), _fmt(nom[1]["capture_time_s"], "s")),
        all(x["capture_time_s"] is not None and x["max_position_error_late_m"] < CAPTURE_RADIUS_M for x in nom))

    p, s = runs["nominal", "pid"], runs["nominal", "smc"]
    start = (_window_iae(p, 0, 2), _window_iae(s, 0, 2))
    trans = (_window_iae(p, TRANSITION_S, TRANSITION_S + 2), _window_iae(s, TRANSITION_S, TRANSITION_S + 2))
    add("SMC reduces the errors faster at the start and at the transition (t = 2π s).",
        "∫ (position error) dt over 0-2 s: PID {:.4g}, SMC {:.4g} m s; over 2π to 2π+2 s: PID {:.4g}, SMC {:.4g} m s".format(
            *start, *trans),
        start[1] < start[0] and trans[1] < trans[0])

    pk = {c: max(m["nominal", c]["tau_R_peak_nm"], m["nominal", c]["tau_L_peak_nm"]) for c in LOOPS}
    pkp = {c: max(m["payload", c]["tau_R_peak_nm"], m["payload", c]["tau_L_peak_nm"]) for c in LOOPS}
    add("SMC's peak wheel torques are lower than PID's.",
        "peak wheel torque magnitude, nominal: PID {:.3g}, SMC {:.3g} N m; with payload: PID {:.3g}, SMC {:.3g} N m".format(
            pk["pid"], pk["smc"], pkp["pid"], pkp["smc"]),
        pk["smc"] < pk["pid"] and pkp["smc"] < pkp["pid"])

    t_pay = runs["payload", "pid"].meta["payload"].time_s
    deg = {c: (_rms_after(runs["nominal", c], t_pay), _rms_after(runs["payload", c], t_pay))
           for c in LOOPS}
    smc_late = m["payload", "smc"]["max_position_error_late_m"]
    add("Under the payload PID degrades after 5 s while SMC keeps tracking.",
        "RMS position error after the payload ({:g} s), nominal -> payload: PID {:.3g} -> {:.3g} m, "
        "SMC {:.3g} -> {:.3g} m; SMC max error after 10 s with payload {}".format(
            t_pay, *deg["pid"], *deg["smc"], _fmt(smc_late, "m")),
        deg["pid"][1] > 2.0 * deg["pid"][0] and deg["pid"][1] > deg["smc"][1]
        and smc_late is not None and smc_late < CAPTURE_RADIUS_M)

    cs, cp = m["payload", "smc"]["capture_time_s"], m["payload", "pid"]["capture_time_s"]
    lead = None if (cs is None or cp is None) else cp - cs
    add("With the payload SMC captures the linear part at about 7.5 s, about 7 s earlier than PID.",
        f"capture time (position error < 5 cm for good): SMC {_fmt(cs, 's')}, PID {_fmt(cp, 's')}"
        + (f", SMC earlier by {lead:.3g} s" if lead is not None else ""),
        cs is not None and abs(cs - 7.5) <= 1.0 and lead is not None and abs(lead - 7.0) <= 2.0)
    return claims


def _metric_records(runs, metrics, gains, setting) -> list[dict]:
    recs = []
    for (scenario, loop), r in runs.items():
        recs.append(dict(scenario=scenario, controller=loop, gains=gains, mode=setting.mode,
                         control_period_s=setting.control_period_s, status=r.status.name.lower(),
                         **metrics[scenario, loop]))
    return recs


def metrics_table(records: list[dict]) -> str:
    """A plain-text table of the main metrics, one row per run."""
    cols = [("scenario", "scenario", "{}"), ("controller", "ctrl", "{}"),
            ("e_x_rms", "e_x rms [m]", "{:.4f}"), ("e_y_rms", "e_y rms [m]", "{:.4f}"),
            ("e_theta_rms", "e_th rms [rad]", "{:.4f}"),
            ("max_position_error_late_m", "max err>10s [m]", "{:.4f}"),
            ("capture_time_s", "capture [s]", "{:.3f}"), ("tau_R_peak_nm", "peak tau_R [Nm]", "{:.3f}"),
            ("tau_L_peak_nm", "peak tau_L [Nm]", "{:.3f}"), ("electrical_energy_j", "energy [J]", "{:.2f}"),
            ("supply_saturated_fraction", "sat frac", "{:.2f}")]
    rows = [[h for _, h, _ in cols]]
    for rec in records:
        rows.append([("-" if rec[k] is None else f.format(rec[k])) for k, _, f in cols])
    widths = [max(len(r[i]) for r in rows) for i in range(len(cols))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _claims_md(claims: list[dict]) -> str:
    out = ["| paper's claim | what our runs show | holds? |", "|---|---|---|"]
    for c in claims:
        out.append(f"| {c['claim']} | {c['evidence']} | {'**holds**' if c['holds'] else '**does not hold**'} |")
    return "\n".join(out)


def _voltage_level_smc(setting: Setting) -> dict:
    """The paper's literal SMC surface at the voltage level, for the record."""
    scenario = load_paper_scenario("nominal", "smc", "paper", setting,
                                   extra=('controller.smc.input_level="voltage"',))
    r = build(scenario).simulate()
    return dict(sigma0=float(abs(r["sigma_2"][0])), metrics=run_metrics(r))


def reproduction_markdown(gains, main, main_claims, main_records, other, other_claims, other_records,
                          vlevel) -> str:
    sat_note = ("fraction of samples with a wheel at the supply limit: "
                + ", ".join(f"{r['scenario']}/{r['controller']} {r['supply_saturated_fraction']:.2f}"
                            for r in other_records))
    return f"""# Reproduction of Yiğit & Sezgin (2023) with ddmr {__version__}

Gain set: **{gains}**. Main setting (in `metrics.json` and `figures/`): **{main.label}**.
{"The paper's model was built in Simulink with continuous blocks, so the continuous-time controller is the setting that matches it best." if main.mode == "continuous" else "The tuned gains are meant for a 1 kHz sampled controller, so that is the main setting."}

Assumptions (the paper leaves these open):

{chr(10).join("- " + a for a in ASSUMPTIONS)}

## Claims, {main.label}

{_claims_md(main_claims)}

```
{metrics_table(main_records)}
```

## Claims, {other.label}

{_claims_md(other_claims)}

```
{metrics_table(other_records)}
```

{sat_note}.
{"With the paper's gains a 1 kHz sampled loop is not what Simulink simulated: the PID's ω loop (K_d = 2.55 through a 5 ms derivative filter) is unstable when sampled, so the wheels chatter between the ±12 V limits and the robot trails the path; the SMC's switching term, Γ/b = 4.7 N m at the torque level, chatters against the limit too. `ddmr reproduce --gains tuned` runs a second gain set (PID 20/65/0.05; SMC α = 100 with a boundary layer φ = 1) that tracks at 1 kHz, also with a 4096-count encoder or one sample of delay; see docs/gains.md." if gains == "paper" else "The paper's gains misbehave at 1 kHz (see `ddmr reproduce` with the default gains); the tuned set is documented in docs/gains.md."}

## The paper's literal SMC surface at the voltage level

With σ = α e + ė on X = (v, ω, v̇, ω̇) and the armature voltage as input (`input_level="voltage"`),
the reaching law σ̇ = −Γ sgn σ with Γ = 55 needs |σ(0)|/Γ = {vlevel["sigma0"]:.0f}/55 ≈ {vlevel["sigma0"] / 55:.0f} s to reach the
surface of the ω channel ({main.label}); until then σ stays nearly constant and the
ω error settles near σ/α instead of 0. Max position error after 10 s: {_fmt(vlevel["metrics"]["max_position_error_late_m"], "m")},
RMS e_y {vlevel["metrics"]["e_y_rms"]:.3g} m. This is why ddmr's default SMC acts at the torque level.

## Files

- `metrics.json`, `metrics.csv`: the four runs of the main setting (units: {", ".join(f"{k} [{u}]" for k, u in list(METRIC_UNITS.items())[:3])}, …, see docs).
- `figures/fig04_*` … `fig21_*`: the paper's figures, main setting; `figures/extra_*`: continuous vs 1 kHz sampled.
- `runs/{{nominal,payload}}_{{pid,smc}}/`: each run of the main setting as a results directory (as `ddmr run` writes it).
- `report.html`: all of it in one interactive page (`ddmr report`); `ddmr animate {{this directory}}` draws the runs driving.
"""


def reproduction_warnings(directory: Path | str) -> list[str]:
    """The warnings of the runs of a reproduction (their ``metadata.json``), each prefixed
    with the run's directory, e.g. ``runs/nominal_pid: ...``."""
    out = []
    for scenario in SCENARIOS:
        for loop in LOOPS:
            path = Path(directory) / "runs" / f"{scenario}_{loop}" / "metadata.json"
            if path.is_file():
                out += [f"runs/{scenario}_{loop}: {w}" for w in json.loads(path.read_text()).get("warnings", [])]
    return out


def reproduce(out_dir: Path, gains: str = "paper", *, formats: tuple[str, ...] = ("png",),
              force: bool = False):
    """Run the study and write ``out_dir`` atomically; returns the main records, the table
    and the written :class:`ddmr.analysis.outputs.Target`.

    ``formats``: file formats of the figures (``"png"``, ``"pdf"``). An existing
    reproduction in ``out_dir`` is replaced only with ``force``; ``out_dir`` is checked
    (and claimed) before anything is simulated.
    """
    with output_directory(out_dir, kind="reproduction", force=force) as target:
        records, table = _reproduce_into(target.tmp, Path(out_dir).name, gains, formats)
    return records, table, target


def _reproduce_into(tmp: Path, name: str, gains: str, formats) -> tuple[list[dict], str]:
    main = main_setting(gains)
    other = SAMPLED_1KHZ if main is CONTINUOUS else CONTINUOUS
    scenarios = study_scenarios(gains, main)
    runs = {key: build(s).simulate() for key, s in scenarios.items()}
    other_runs = run_study(gains, other)
    for r in list(runs.values()) + list(other_runs.values()):
        if not r.ok:
            raise RuntimeError(f"a run diverged at t = {r.diverged_at_s} s ({r.meta['controller'].name}).")
    mets = {k: run_metrics(r) for k, r in runs.items()}
    other_mets = {k: run_metrics(r) for k, r in other_runs.items()}
    records = _metric_records(runs, mets, gains, main)
    other_records = _metric_records(other_runs, other_mets, gains, other)
    claims, other_claims = check_claims(runs, mets), check_claims(other_runs, other_mets)

    motors = scenarios["nominal", "pid"].motors.model_dump()
    note = (f"ddmr {__version__}, {gains} gains. Motors ASSUMED (the paper gives none, SPEC 1.4): "
            f"{describe_motor(motors, short=True)}.")
    fig_dir = tmp / "figures"
    nominal = {c: runs["nominal", c] for c in LOOPS}
    payload = {c: runs["payload", c] for c in LOOPS}
    jobs = paper_figure_jobs(nominal, payload, fig_dir, setting=main.label, note=note, formats=formats)
    by_setting = {main: runs, other: other_runs}
    for scenario in SCENARIOS:
        compare = {f"{loop.upper()}, {s.label}": by_setting[s][scenario, loop]
                   for loop in LOOPS for s in (CONTINUOUS, SAMPLED_1KHZ)}
        jobs.append(functools.partial(
            plot_position_error_settings, compare, fig_dir / f"extra_position_error_{scenario}.png",
            f"Position error, continuous vs 1 kHz sampled, {scenario} ({gains} gains)", note=note,
            formats=formats))
    with Drawing(jobs) as drawing:        # the figures are drawn in other processes meanwhile
        _write_study(tmp, name, gains, main, other, scenarios, runs, records, other_records, claims,
                     other_claims)
        drawing.wait()
    return records, metrics_table(records)


def _write_study(tmp, name, gains, main, other, scenarios, runs, records, other_records, claims,
                 other_claims) -> None:
    """The files of a reproduction but its figures: metrics, reproduction.md, the runs, the report."""
    doc = dict(ddmr_version=__version__, gains=gains, setting=dict(
        mode=main.mode, control_period_s=main.control_period_s, substeps=runs["nominal", "pid"].meta["substeps"], label=main.label,
        why=("continuous blocks, as the paper's Simulink model" if main.mode == "continuous"
             else "the tuned gains are designed for a 1 kHz sampled controller")),
        assumptions=ASSUMPTIONS, units=METRIC_UNITS, runs=records, claims=claims)
    (tmp / "metrics.json").write_text(json.dumps(doc, indent=2) + "\n")
    buf = io.StringIO()
    fields = list(dict.fromkeys(k for rec in records for k in rec))    # payload runs have more metrics
    writer = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    writer.writerows({k: ("" if rec.get(k) is None else rec[k]) for k in fields} for rec in records)
    (tmp / "metrics.csv").write_text(buf.getvalue())
    (tmp / "reproduction.md").write_text(reproduction_markdown(
        gains, main, claims, records, other, other_claims, other_records, _voltage_level_smc(main)))
    written = []
    for (scenario, loop), s in scenarios.items():
        run_dir = tmp / "runs" / f"{scenario}_{loop}"
        run_dir.mkdir(parents=True)
        # the signals the report and the animation draw; the figures are those of figures/
        s = s.model_copy(update=dict(output=s.output.model_copy(update=dict(
            signals=list(PLOT_SIGNALS), figures=False))))
        r = runs[scenario, loop]
        run_metrics_, meta = write_run(run_dir, s, r, wall_time_s=r.meta["wall_time_s"])
        written.append(written_run(run_dir, s, r, run_metrics_, meta, s.output.signals))
    # the report from what was just written, in memory (`ddmr report DIR` reads the same from the files)
    study = json.loads(json.dumps({k: v for k, v in doc.items() if k not in ("runs", "claims")}))
    write_report(make_results(written, json.loads(json.dumps(claims)), study, (name,)), tmp / "report.html")
