"""Seconds per 20 s paper run: the single-run engine and the batch engine, in one process.

Runs the paper's payload scenario (20 s, 1 kHz sampled control, DC motors, KBBC + tuned
PID, 1 kg at 5 s) through the single-run engine (best of 5) and through the batch engine
at several batch sizes and durations, after a first call that compiles the kernels or
loads them from numba's cache (timed and reported on its own), and prints the ratios.

    python benchmarks/bench_batch.py [--substeps 4] [--sizes 1 1024 10000] [--durations 10 20 40]
    python benchmarks/bench_batch.py --cold      # compile from scratch (empty numba cache)
"""

import argparse
import os
import sys
import tempfile
import time


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--substeps", type=int, default=4)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 16, 1024])
    ap.add_argument("--durations", type=float, nargs="*", default=[],
                    help="also time a batch of the largest size at these durations [s]")
    ap.add_argument("--cold", action="store_true", help="compile into an empty numba cache")
    args = ap.parse_args()
    if args.cold:
        os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="ddmr-bench-cache-")
    t0 = time.perf_counter()
    import numba

    from ddmr.scenario import build, validate_data
    from ddmr.sim.batch import simulate_batch
    print(f"import: {time.perf_counter() - t0:.2f} s; numba {numba.__version__}, "
          f"{numba.get_num_threads()} threads, Python {sys.version.split()[0]}")

    def make(duration_s=20.0):
        return build(validate_data({
            "disturbances": {"payload": [{"mass_kg": 1.0, "time_s": 5.0}]},
            "controller": {"pid": {"kp": 20.0, "ki": 65.0, "kd": 0.05}},
            "simulation": {"mode": "sampled", "substeps": args.substeps, "duration_s": duration_s}}))
    spec = make()
    t = time.perf_counter()
    spec.simulate()
    simulate_batch([spec])
    simulate_batch([spec] * 16)
    print(f"first calls ({'cold compile' if args.cold else 'compile or cache load'}): "
          f"{time.perf_counter() - t:.2f} s, not counted below")
    single = min(_timed(spec.simulate) for _ in range(5))
    print(f"single-run engine: {1e3 * single:.1f} ms per run (every signal logged; best of 5)")
    for n in args.sizes:
        specs = [spec] * n
        dt = _timed(lambda: simulate_batch(specs))
        print(f"batch of {n:>6}: {dt:8.3f} s, {1e3 * dt / n:6.3f} ms per run, "
              f"{single / (dt / n):6.2f}x the single-run engine")
    n = max(args.sizes)
    for duration in args.durations:
        specs = [make(duration)] * n
        dt = _timed(lambda: simulate_batch(specs))
        print(f"batch of {n:>6} at {duration:4.0f} s: {dt:8.3f} s, {1e3 * dt / n:6.3f} ms per run, "
              f"{1e3 * dt / n / duration:6.4f} ms per simulated second")


def _timed(f):
    t = time.perf_counter()
    f()
    return time.perf_counter() - t


if __name__ == "__main__":
    main()
