"""End to end: each command's wall time beside the time of its simulations alone, in the same run.

Each command runs in a fresh interpreter (as a user starts it), with the simulation entry
points wrapped by a timer: the single-run engine (:func:`ddmr.sim.engine.simulate`) and the
batch engine (:func:`ddmr.sim.batch.simulate_batch`). The ratio is the command's wall time
(imports, writing, drawing and all) over the time spent in those. Run it warm (after a first
run has compiled the kernels); ``--cold`` first empties a private numba cache, so that the
first command compiles.

    python benchmarks/bench_end_to_end.py [--repeat 3] [--sweep-runs 10000] [--cold] [--only sweep]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "src" / "ddmr" / "scenarios" / "paper_payload_pid.toml"

SWEEP = """scenario = "{base}"
runs = {runs}
seed = 3
controllers = ["pid"]
[parameters]
"disturbances.payload[0].mass_kg" = {{ dist = "uniform", low = 0.0, high = 2.0 }}
"disturbances.mismatch.chassis_mass_kg" = {{ dist = "uniform", low = 0.9, high = 1.1 }}
"""


def child(argv: list[str]) -> None:
    """Run ``ddmr ARGV`` in this interpreter with the engines timed; print a JSON line."""
    start = time.perf_counter()
    from ddmr.sim import batch, engine
    spent = {"simulate": 0.0, "simulate_batch": 0.0}

    def timed(module, name):
        f = getattr(module, name)

        def wrapper(*a, **k):
            t = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                spent[name] += time.perf_counter() - t
        setattr(module, name, wrapper)
        return wrapper

    timed(engine, "simulate")                 # (RunSpec.simulate looks it up at each call)
    wrapped = timed(batch, "simulate_batch")
    import ddmr.sweep.run as sweep_run
    sweep_run.simulate_batch = wrapped        # (imported by name there)
    from ddmr.cli import main
    rc = main(argv)
    wall = time.perf_counter() - start
    print(json.dumps(dict(rc=rc, wall_s=wall, sim_s=spent["simulate"] + spent["simulate_batch"])), file=sys.__stdout__)


def measure(argv: list[str], cwd: Path, env: dict) -> dict:
    t = time.perf_counter()
    res = subprocess.run([sys.executable, __file__, "--child", *argv], cwd=cwd, env=env, capture_output=True,
                         text=True, timeout=3600)
    outer = time.perf_counter() - t
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("{")]
    if res.returncode != 0 or not lines:
        raise SystemExit(f"ddmr {' '.join(argv)} failed:\n{res.stdout[-2000:]}\n{res.stderr[-2000:]}")
    doc = json.loads(lines[-1])
    doc["process_s"] = outer          # the interpreter's start and exit too
    return doc


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        return child(sys.argv[2:])
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--sweep-runs", type=int, default=10_000)
    ap.add_argument("--cold", action="store_true", help="first empty a private numba cache and time that run")
    ap.add_argument("--only", nargs="+", choices=("reproduce", "run", "sweep"), help="time only these commands")
    args = ap.parse_args()
    env = dict(os.environ)
    work = Path(tempfile.mkdtemp(prefix="ddmr-bench-"))
    try:
        if args.cold:
            env["NUMBA_CACHE_DIR"] = str(work / "numba-cache")
            env["DDMR_CACHE_DIR"] = str(work / "ddmr-cache")
            d = measure(["reproduce", "--out", str(work / "cold")], work, env)
            w = measure(["reproduce", "--out", str(work / "warm")], work, env)
            print(f"cold ddmr reproduce: {d['process_s']:.1f} s (its simulations, compiling included: "
                  f"{d['sim_s']:.1f} s); warm {w['process_s']:.1f} s: cold / warm = {d['process_s'] / w['process_s']:.2f}")
            c = measure(["compare", str(PAPER), "--controllers", "all", "--out", str(work / "compare")], work, env)
            print(f"ddmr compare --controllers all, cold after reproduce (every law's kernels): {c['process_s']:.1f} s")
        # the sweep's base: the paper's payload run with the 1 kHz sampled controller (the batch
        # engine's SIMD lanes; a continuous-mode sweep runs run by run)
        (work / "base.toml").write_text(PAPER.read_text().replace('mode = "continuous"', 'mode = "sampled"'))
        (work / "sweep.toml").write_text(SWEEP.format(base="base.toml", runs=args.sweep_runs))
        commands = {
            "ddmr reproduce": lambda i: ["reproduce", "--out", str(work / f"rep{i}")],
            "ddmr run (paper payload, figures)": lambda i: ["run", str(PAPER), "--out", str(work / f"run{i}")],
            f"ddmr sweep ({args.sweep_runs:,} runs)": lambda i: ["sweep", str(work / "sweep.toml"),
                                                                 "--out", str(work / f"sweep{i}")],
        }
        if args.only:
            commands = {name: argv for name, argv in commands.items() if name.split()[1] in args.only}
        print(f"{'command':38} {'wall [s]':>9} {'in-process [s]':>15} {'simulations [s]':>16} {'ratio':>6}")
        for name, argv in commands.items():
            best = min((measure(argv(i), work, env) for i in range(args.repeat)), key=lambda d: d["process_s"])
            print(f"{name:38} {best['process_s']:9.2f} {best['wall_s']:15.2f} {best['sim_s']:16.2f} "
                  f"{best['process_s'] / best['sim_s']:6.2f}", flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
