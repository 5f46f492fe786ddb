"""Where the engines stand (issue 4 groundwork): seconds per 20 s paper run.

Runs the paper's payload scenario (20 s, 1 kHz, DC motors, KBBC + tuned PID) through the
single-run engine and through the batch engine at several batch sizes, after a warm-up
call that compiles (or loads from cache) every kernel, and prints the ratios.

    python benchmarks/bench_batch.py [--substeps 2]
"""

import argparse
import time

from ddmr.scenario import build, validate_data
from ddmr.sim.batch import simulate_batch


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--substeps", type=int, default=4)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 16, 128])
    ap.add_argument("--durations", type=float, nargs="*", default=[],
                    help="also time a batch of the largest size at these durations [s]")
    args = ap.parse_args()

    def make(duration_s=20.0):
        return build(validate_data({
            "disturbances": {"payload": [{"mass_kg": 1.0, "time_s": 5.0}]},
            "controller": {"pid": {"kp": 20.0, "ki": 65.0, "kd": 0.05}},
            "simulation": {"substeps": args.substeps, "duration_s": duration_s}}))
    spec = make()
    t = time.perf_counter()
    spec.simulate()
    simulate_batch([spec])
    print(f"compile or cache load: {time.perf_counter() - t:.2f} s")
    t = time.perf_counter()
    spec.simulate()
    single = time.perf_counter() - t
    print(f"single-run engine: {1e3 * single:.1f} ms per run (log of every signal kept)")
    for n in args.sizes:
        t = time.perf_counter()
        simulate_batch([spec] * n)
        dt = time.perf_counter() - t
        print(f"batch of {n:>5}: {dt:7.3f} s, {1e3 * dt / n:6.2f} ms per run, "
              f"{single / (dt / n):5.2f}x the single-run engine")
    n = max(args.sizes)
    for duration in args.durations:
        specs = [make(duration)] * n
        t = time.perf_counter()
        simulate_batch(specs)
        dt = time.perf_counter() - t
        print(f"batch of {n:>5} at {duration:4.0f} s: {dt:7.3f} s, {1e3 * dt / n:6.2f} ms per run, "
              f"{1e3 * dt / n / duration:5.3f} ms per simulated second")


if __name__ == "__main__":
    main()
