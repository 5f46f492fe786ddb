"""Where a cold compile goes: numba's compile events of the first single run, the first
per-run batch and the first SIMD batch of the paper's payload scenario (KBBC + PID, 1 kHz
sampled), each compiled function with the seconds it took, nested as numba compiled them.

    python benchmarks/compile_profile.py [--min-s 0.5]

Runs in private, empty numba and ddmr caches (so every number is a compile, never a
cache load). A function listed under another was compiled while compiling it, and its
time is part of the outer one's.
"""

import argparse
import os
import tempfile
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--min-s", type=float, default=0.5, help="list only compiles that took longer [s]")
    args = ap.parse_args()
    os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="ddmr-profile-numba-")
    os.environ["DDMR_CACHE_DIR"] = tempfile.mkdtemp(prefix="ddmr-profile-ddmr-")
    from numba.core import event

    from ddmr.scenario import build, validate_data
    from ddmr.sim.batch import simulate_batch

    done = []

    class Listener(event.Listener):
        def __init__(self):
            self.started = {}

        def on_start(self, ev):
            self.started[id(ev.data["dispatcher"]), str(ev.data["args"])] = time.perf_counter()

        def on_end(self, ev):
            t0 = self.started.pop((id(ev.data["dispatcher"]), str(ev.data["args"])))
            done.append((time.perf_counter() - t0, ev.data["dispatcher"].py_func.__qualname__, len(self.started)))

    event.register("numba:compile", Listener())
    spec = build(validate_data({"disturbances": {"payload": [{"mass_kg": 1.0, "time_s": 1.0}]},
                                "controller": {"pid": {"kp": 20.0, "ki": 65.0, "kd": 0.05}},
                                "simulation": {"mode": "sampled", "substeps": 4, "duration_s": 2.0}}))
    for what, call in (("single run (ddmr.simulate)", spec.simulate),
                       ("batch, run by run (1 run)", lambda: simulate_batch([spec])),
                       ("batch, SIMD lanes (16 runs)", lambda: simulate_batch([spec] * 16))):
        t0 = time.perf_counter()
        call()
        print(f"{what}: {time.perf_counter() - t0:.1f} s")
    print(f"\ncompiles over {args.min_s} s (nested as compiled; the generated dispatch is `f`):")
    for seconds, name, depth in done:
        if seconds >= args.min_s:
            print(f"{seconds:7.1f} s  {'  ' * depth}{name}")


if __name__ == "__main__":
    main()
