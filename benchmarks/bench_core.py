"""Issue 11's budget: the open core against a base commit, in one run, on the same machine.

For the base (a git ref, checked out into a temporary worktree) and for this tree, each in
a fresh process with its own empty numba cache: the cold compile of what ``ddmr
reproduce`` needs of the single-run engine (PID and SMC, sampled and continuous), a 20 s
single run (best of 5), and the 10,000-run payload batch (the tuned PID, 1 kg at 5 s,
4 substeps). Prints both and the ratios.

    python benchmarks/bench_core.py --base 2b95383 [--runs 10000]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

_CHILD = r"""
import json, sys, time
t = time.perf_counter()
from ddmr import Plant, simulate
from ddmr.control import make_controller
from ddmr.scenario import build, validate_data
from ddmr.sim.batch import simulate_batch
from ddmr.trajectory import SineThenLine
out = {"import_s": time.perf_counter() - t}
t = time.perf_counter()
for loop in ("pid", "smc"):
    for mode in ("sampled", "continuous"):
        simulate(Plant(), make_controller(loop, "tuned"), SineThenLine(), duration_s=1.0, mode=mode)
out["cold_compile_single_s"] = time.perf_counter() - t
spec = build(validate_data({"disturbances": {"payload": [{"mass_kg": 1.0, "time_s": 5.0}]},
                            "controller": {"pid": {"kp": 20.0, "ki": 65.0, "kd": 0.05}},
                            "simulation": {"mode": "sampled", "substeps": 4, "duration_s": 20.0}}))
best = []
for _ in range(5):
    t = time.perf_counter(); spec.simulate(); best.append(time.perf_counter() - t)
out["single_run_s"] = min(best)
t = time.perf_counter()
simulate_batch([spec] * 16)
out["cold_compile_lanes_s"] = time.perf_counter() - t
n = int(sys.argv[1])
t = time.perf_counter()
r = simulate_batch([spec] * n)
out["batch_s"] = time.perf_counter() - t
out["batch_runs"] = n
out["check"] = float(r["max_position_error_late_m"][0])
print(json.dumps(out))
"""


def measure(src: Path, runs: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(src), NUMBA_CACHE_DIR=tempfile.mkdtemp(prefix="ddmr-bench-"))
    done = subprocess.run([sys.executable, "-c", _CHILD, str(runs)], env=env, capture_output=True, text=True,
                          cwd=tempfile.gettempdir(), check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--base", required=True, help="git ref of the baseline")
    ap.add_argument("--runs", type=int, default=10_000)
    args = ap.parse_args()
    root = Path(__file__).resolve().parents[1]
    wt = Path(tempfile.mkdtemp(prefix="ddmr-base-"))
    subprocess.run(["git", "-C", str(root), "worktree", "add", "--detach", "-f", str(wt), args.base],
                   check=True, capture_output=True)
    try:
        base = measure(wt / "src", args.runs)
        new = measure(root / "src", args.runs)
    finally:
        subprocess.run(["git", "-C", str(root), "worktree", "remove", "--force", str(wt)], capture_output=True)
    print(f"{'':28} {'base ' + args.base:>16} {'this tree':>12} {'ratio':>7}")
    for key in ("cold_compile_single_s", "cold_compile_lanes_s", "single_run_s", "batch_s", "check"):
        print(f"{key:28} {base[key]:16.4g} {new[key]:12.4g} {new[key] / base[key]:7.3f}")


if __name__ == "__main__":
    main()
