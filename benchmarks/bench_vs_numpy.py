"""The compiled batch engine against a numpy-vectorised batch, in the same process.

    python benchmarks/bench_vs_numpy.py [--runs 256] [--duration 20]

First checks that the numpy baseline gives the engine's final states (to 1e-6 relative:
same equations, a different operation order), then times both on the same runs.
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))      # the baseline lives beside this script
from numpy_baseline import run as numpy_run  # noqa: E402

from ddmr.scenario import build, validate_data  # noqa: E402
from ddmr.sim.batch import simulate_batch  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=256)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--substeps", type=int, default=4)
    args = ap.parse_args()
    spec = build(validate_data({
        "disturbances": {"payload": [{"mass_kg": 1.0, "time_s": 5.0}]},
        "controller": {"pid": {"kp": 20.0, "ki": 65.0, "kd": 0.05}},
        "simulation": {"duration_s": args.duration, "substeps": args.substeps}}))
    single = spec.simulate()
    final = np.array([single[k][-1] for k in ("x", "y", "theta", "v", "omega", "i_R", "i_L")])
    check = numpy_run(spec, 2)[0]
    err = np.max(np.abs(check - final) / np.maximum(1.0, np.abs(final)))
    print(f"numpy baseline vs engine, final state: max relative difference {err:.2e}")
    assert err < 1e-6, "the baseline does not compute the same run"
    simulate_batch([spec])                               # compile or load from cache
    t = time.perf_counter()
    numpy_run(spec, args.runs)
    t_np = time.perf_counter() - t
    t = time.perf_counter()
    simulate_batch([spec] * args.runs)
    t_nb = time.perf_counter() - t
    print(f"{args.runs} runs of {args.duration:g} s: numpy {t_np:.2f} s ({1e3 * t_np / args.runs:.2f} ms/run), "
          f"batch engine {t_nb:.2f} s ({1e3 * t_nb / args.runs:.2f} ms/run): {t_np / t_nb:.2f}x")


if __name__ == "__main__":
    main()
