"""How fast `ddmr tune` is: 100 trials of a PID tuning over a 256-run robustness set
(25,600 runs of 20 s, the paper's robot at 1 kHz), against the batch engine alone on the
same runs, in this process.

    python benchmarks/bench_tune.py [--trials 100]

Prints the trials per second, the time in the batch engine (``simulate_batch``) and the
share of the time in Python around it (building the candidates' runs, the pruning
analysis, Optuna and its SQLite storage, the held-out runs and the report).
"""

import argparse
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=100)
    args = ap.parse_args()
    import ddmr.sim.batch as batch
    import ddmr.sweep.run as sweep_run
    from ddmr.analysis import tune
    engine = [0.0]
    inner = batch.simulate_batch

    def timed(*a, **k):
        t = time.perf_counter()
        try:
            return inner(*a, **k)
        finally:
            engine[0] += time.perf_counter() - t
    sweep_run.simulate_batch = timed
    paper = ROOT / "src" / "ddmr" / "scenarios" / "paper_payload_pid.toml"
    robust = ROOT / "examples" / "tuning" / "robust.toml"
    settings = tune.new_settings(paper, ['simulation.mode="sampled"'], "pid", robust, objectives=["error"],
                                 sampler="tpe", seed=0, ranges={}, params=None, penalty_saturation_m=0.01,
                                 penalty_chatter_m=0.01, held_out_runs=None)
    warm = tune.Robust(paper, ['simulation.mode="sampled"'], robust, "pid")
    warm.evaluate({"kp": 20.0, "ki": 65.0, "kd": 0.05})          # compile (or load) the kernels first
    engine[0] = 0.0
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        doc = tune.run_study(settings, Path(d), trials=args.trials)
        total = time.perf_counter() - t0
    n = doc["trials_complete"] + doc["trials_pruned"]
    print(f"{n} trials ({doc['trials_complete']} simulated, {doc['trials_pruned']} pruned) of "
          f"{doc['robustness_runs']} runs, plus 2 x {doc['held_out']['runs']} held-out runs: {total:.1f} s, "
          f"{n / total:.2f} trials/s")
    print(f"batch engine: {engine[0]:.1f} s; Python around it: {total - engine[0]:.1f} s "
          f"({100 * (total - engine[0]) / total:.0f} %)")


if __name__ == "__main__":
    main()
