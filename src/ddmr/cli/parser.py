"""The argument parser of ``ddmr``: one subcommand per command module, each run by the
``func`` it sets (read from its module each time the parser is built)."""

from __future__ import annotations

import argparse

from .. import __version__
from . import analyze, compare, plant, report, reproduce, run, sweep, tune, validate
from .common import UserError


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line instead of usage + message
        raise UserError(f"{message} (see `{self.prog} --help`)")


def _add_format_option(parser) -> None:
    """``--format``, parsed by :func:`ddmr.cli.common.parse_formats`, for the commands that write figures."""
    parser.add_argument("--format", default="png", metavar="png|pdf|png,pdf",
                        help="file format(s) of the figures (default png)")


def _add_force_option(parser, what: str) -> None:
    parser.add_argument("--force", action="store_true", help=f"replace {what}")


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="ddmr", description="Trajectory tracking of differential-drive mobile robots.")
    parser.add_argument("--version", action="version", version=f"ddmr {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("plant", help="replay wheel inputs from a CSV through the robot model",
                       description="Replay wheel inputs through the model: the robot, motors and actuator "
                                   "of --scenario FILE (its real plant: disturbances.mismatch applied; its "
                                   "payload events are not, use --payload), else the Table A1 robot with the "
                                   "SPEC's ASSUMED motor. Each input row is "
                                   "held until the next row's time (the last row's time ends the replay); "
                                   "the robot starts at rest at (0, 0, 0) at the first row's time (t need not "
                                   "start at 0; --payload's time is on the same clock). Inputs beyond the "
                                   "supply (or torque limit) are clipped to it, with a warning. Limits: "
                                   "64 MiB of inputs, 2e8 integrator steps of 0.25 ms (50,000 s of inputs, "
                                   "about half a minute; a step shorter than 0.25 ms where a scenario's "
                                   "motors need it, the same criterion as simulation.substeps = \"auto\").")
    p.add_argument("--inputs", required=True, metavar="IN.csv",
                   help="header t,u_R,u_L (volts, dc) or t,tau_R,tau_L (N m, torque), then at least 2 rows "
                        "of plain decimal numbers with t [s] increasing; UTF-8, any line ends")
    p.add_argument("--out", required=True, metavar="OUT.csv",
                   help="one row per input row: t,x,y,theta,v,omega[,i_R,i_L] (SI units)")
    p.add_argument("--scenario", metavar="FILE",
                   help="a scenario file whose robot, motors and actuator (and mismatch) are replayed")
    p.add_argument("--actuator", choices=("dc", "torque"), default=None,
                   help="actuator model (default dc, or the scenario's; must agree with it)")
    p.add_argument("--payload", metavar="KG@SECONDS", help="add a payload, e.g. 1.0@5")
    p.add_argument("--model", choices=("reduced", "mujoco"), default=None,
                   help="reduced: the reduced Lagrange model, no-slip wheels (default, or the scenario's "
                        "plant.model); mujoco: a MuJoCo multibody on wheel-ground friction (the scenario's "
                        "[plant] settings, else MuJoCo's defaults; each input interval must be a whole number "
                        "of its 0.1 ms steps)")
    _add_force_option(p, "an existing OUT.csv")
    p.set_defaults(func=plant.cmd_plant)
    r = sub.add_parser("reproduce", help="reproduce the paper's whole study",
                       description="Nominal and 1 kg payload runs with KBBC+PID and KBBC+SMC; writes "
                                   "figures/, metrics.json, metrics.csv and reproduction.md.")
    r.add_argument("--out", default="ddmr-reproduction", metavar="DIR",
                   help="output directory (default ./ddmr-reproduction)")
    r.add_argument("--gains", choices=("paper", "tuned"), default="paper",
                   help="paper: Table A2 (default); tuned: retuned for a 1 kHz sampled loop")
    _add_format_option(r)
    _add_force_option(r, "an earlier reproduction in DIR")
    r.set_defaults(func=reproduce.cmd_reproduce)
    rp = sub.add_parser("report", help="one self-contained HTML page comparing runs",
                        description="Compare results directories (of `ddmr run`, or a `ddmr reproduce` "
                                    "directory) in one HTML file that opens without network: scenarios, "
                                    "metrics with the best value marked, interactive plots, the paper's claims.")
    rp.add_argument("dirs", nargs="+", metavar="RESULTS_DIR")
    rp.add_argument("--out", default="report.html", metavar="FILE.html", help="default ./report.html")
    rp.add_argument("--title", help="the page title (default: what is compared)")
    _add_force_option(rp, "an existing FILE.html")
    rp.set_defaults(func=report.cmd_report)
    an = sub.add_parser("animate", help="a GIF or MP4 of the robots driving their runs",
                        description="Animate one or more runs overlaid (result directories of `ddmr run`, or "
                                    "a `ddmr reproduce` directory): robot to scale, reference point, trail, "
                                    "clock, payload once it lands; a diverged run up to its divergence, marked. "
                                    "Frame k shows t = k*speed/fps; at most 20,000 frames (about 17 min to "
                                    "render), checked before any work.")
    an.add_argument("dirs", nargs="+", metavar="RESULTS_DIR")
    an.add_argument("--out", default="animation.gif", metavar="FILE.gif|FILE.mp4",
                    help="default ./animation.gif; .mp4 needs pip install 'ddmr[video]'")
    an.add_argument("--fps", type=int, default=20, metavar="N", help="frames per second (default 20)")
    an.add_argument("--speed", type=_float, default=1.0, metavar="X",
                    help="simulated seconds per second of video (default 1)")
    an.add_argument("--title", help="the title on every frame (default: the runs compared)")
    _add_force_option(an, "an existing video file")
    an.set_defaults(func=report.cmd_animate)
    i = sub.add_parser("init", help="write a commented example scenario (the paper's nominal run)")
    i.add_argument("path", nargs="?", default="scenario.toml", metavar="PATH",
                   help="where to write it (default scenario.toml)")
    i.add_argument("--force", action="store_true", help="overwrite an existing file")
    i.set_defaults(func=validate.cmd_init)
    v = sub.add_parser("validate", help="check scenario files and report every problem in each")
    v.add_argument("files", nargs="+", metavar="FILE")
    v.set_defaults(func=validate.cmd_validate)
    u = sub.add_parser("run", help="run one scenario into a results directory",
                       description="Simulate FILE and write its results directory (scenario.toml, the time "
                                   "series, metrics.json, figures/, metadata.json); exit 1 if the run diverged. "
                                   "Limits, checked before any work, with the estimate in the message: 10 M "
                                   "samples; memory at most half the machine's (at most 8 GiB); the time series "
                                   "within the free disk; about an hour of work: 8e9 integrator steps sampled, "
                                   "1.5e9 continuous (samples x substeps), 3e6 NMPC solve steps (solves x "
                                   "horizon_steps), 2e8 MuJoCo steps (duration_s / plant.timestep_s).")
    u.add_argument("file", metavar="FILE")
    u.add_argument("--out", metavar="DIR", help="results directory, new or empty (default ./ddmr-runs/NAME, "
                                                "or NAME-2, -3 ... if that exists)")
    u.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a key, e.g. --set controller.pid.kp=50 (TOML value; repeatable)")
    _add_format_option(u)
    _add_force_option(u, "an earlier results directory DIR (only if it holds nothing but ddmr's files)")
    u.set_defaults(func=run.cmd_run)
    w = sub.add_parser("sweep", help="run a sweep of scenarios (distributions over keys), resumable",
                       description="Run every draw of a sweep file with each controller through the "
                                   "batch engine; completed chunks are kept, so an interrupted sweep "
                                   "finishes with --resume DIR.")
    w.add_argument("file", nargs="?", metavar="SWEEP.toml")
    w.add_argument("--out", metavar="DIR", help="results directory, new or empty")
    w.add_argument("--resume", metavar="DIR", help="finish an interrupted sweep in DIR (checked first)")
    w.add_argument("--chunk-size", type=int, default=None, metavar="N",
                   help="runs per chunk (default 256; a resumed sweep keeps the one it started with)")
    _add_force_option(w, "an earlier sweep in DIR with a new one (only if it holds nothing but ddmr's files)")
    w.add_argument("--engine", choices=("local", "dask"), default="local",
                   help="local: the batch engine on this machine's cores (default); dask: chunks "
                        "sent to a Dask cluster")
    w.add_argument("--scheduler", metavar="ADDRESS", help="the Dask scheduler, with --engine dask")
    w.set_defaults(func=sweep.cmd_sweep)
    cm = sub.add_parser("compare", help="run tracking-law + velocity-loop combinations on one scenario, ranked",
                        description="Run each combination TRACKING+LOOP on SCENARIO (and, with --sweep, on the "
                                    "same draws of a sweep file, through the batch engine); write DIR/ranking.json, "
                                    "ranking.csv, report.html and figures/, and print the ranking (docs/compare.md).")
    cm.add_argument("file", metavar="SCENARIO")
    cm.add_argument("--controllers", required=True, metavar="TRACKING+LOOP,...|all",
                    help="e.g. kbbc+pid,kbbc+smc; all: every tracking law x every velocity loop")
    cm.add_argument("--sweep", metavar="SWEEP.toml",
                    help="also run its draws (runs, seed, parameters) on SCENARIO with every combination")
    cm.add_argument("--rank-by", metavar="METRIC",
                    help="a metric key (default max_position_error_late_m), wall_time_s; with --sweep "
                         "p50_KEY, p95_KEY (default p95_max_position_error_late_m), captured_fraction, "
                         "diverged_fraction")
    cm.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a key of SCENARIO, as ddmr run --set (repeatable)")
    cm.add_argument("--out", required=True, metavar="DIR", help="results directory, new or empty")
    _add_force_option(cm, "an earlier results directory DIR (only if it holds nothing but ddmr's files)")
    cm.set_defaults(func=compare.cmd_compare)
    az = sub.add_parser("analyze", help="is the sampled loop stable, and up to which period? (poles, margins)",
                        description="Linearise the scenario's closed loop (the engine's own one-sample map) about "
                                    "a straight line; print its spectral radius, each velocity loop's gain and "
                                    "phase margins and the largest stable control period (docs/analyze.md).")
    az.add_argument("file", metavar="SCENARIO")
    az.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a key, as ddmr run --set (repeatable)")
    az.add_argument("--speed", type=float, metavar="M_S",
                    help="the straight line's speed [m/s] (default: the reference's largest)")
    az.add_argument("--no-period-search", action="store_true", help="skip the search of the largest stable period")
    az.add_argument("--json", action="store_true", help="print the analysis as JSON")
    az.add_argument("--check", action="store_true",
                    help="exit 1, with a one-line reason, unless the loop is stable (unstable or marginal); for scripts")
    az.add_argument("--figures", metavar="DIR", help="write bode.png and poles.png into DIR (new or empty)")
    _add_force_option(az, "an earlier --figures DIR (only if it holds nothing but ddmr's files)")
    az.set_defaults(func=analyze.cmd_analyze)
    tu = sub.add_parser("tune", help="a velocity loop's gains chosen by optimisation over a robustness set",
                        description="Optuna over the loop's gains, each candidate scored on the draws of a sweep "
                                    "file through the batch engine (p95 of the late error plus penalties), "
                                    "unstable candidates pruned by ddmr analyze; the study in DIR/study.db "
                                    "(--resume DIR continues it); DIR/tuned.toml, tuning.json, report.html "
                                    "(docs/tune.md).")
    tu.add_argument("file", nargs="?", metavar="SCENARIO")
    tu.add_argument("--loop", metavar="LOOP", help="the velocity loop to tune (pid, smc, sta, computed_torque, ...)")
    tu.add_argument("--robust", metavar="SWEEP.toml", help="the robustness set: a sweep file's runs, seed, parameters")
    tu.add_argument("--trials", type=int, metavar="N", help="trials in all (default 100; with --resume: "
                                                            "the study's own number, or more)")
    tu.add_argument("--out", metavar="DIR", help="the study's directory, new or empty")
    _add_force_option(tu, "an earlier study in DIR (only if it holds nothing but ddmr's files)")
    tu.add_argument("--resume", metavar="DIR", help="continue the study in DIR (its files checked unchanged)")
    tu.add_argument("--sampler", default="tpe", choices=("tpe", "cmaes"), help="Optuna's sampler (default tpe)")
    tu.add_argument("--objectives", default="error", metavar="error|error,energy",
                    help="error (default), or error,energy: a Pareto front (NSGA-II)")
    tu.add_argument("--seed", type=int, default=0, help="the sampler's seed (default 0)")
    tu.add_argument("--params", metavar="KEY,...", help="the gains to tune (default: every log-scale gain)")
    tu.add_argument("--range", action="append", default=[], metavar="KEY=LO:HI",
                    help="a gain's search range (default: 1/30 to 30 times the scenario's value)")
    tu.add_argument("--penalty-saturation", type=float, default=0.01, metavar="M",
                    help="metres of objective per unit of mean saturated fraction (default 0.01)")
    tu.add_argument("--penalty-chatter", type=float, default=0.01, metavar="M",
                    help="metres of objective per unit of mean chatter (default 0.01)")
    tu.add_argument("--held-out", type=int, metavar="N", help="fresh draws for the final comparison (default: as many "
                                                             "as the robustness set)")
    tu.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a key of SCENARIO, as ddmr run --set (repeatable)")
    tu.set_defaults(func=tune.cmd_tune)
    sc = sub.add_parser("schema", help="print the scenario JSON Schema")
    sc.add_argument("--markdown", action="store_true", help="print the key reference (docs/scenarios.md) instead")
    sc.set_defaults(func=validate.cmd_schema)
    return parser

