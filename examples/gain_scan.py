"""Scan PID and SMC gains at a 1 kHz sampled rate (docs/gains.md).

Each candidate is scored on its worst case over four runs of the paper's experiment:
nominal, the 1 kg payload at 5 s, a 4096-count wheel encoder, and one sample of delay.
Prints the best candidates with the worst max position error after 10 s and the worst
fraction of samples with a wheel at the supply limit.
"""

import itertools

import numpy as np

from ddmr import (Payload, PIDGains, PIDVelocity, Plant, SineThenLine, SlidingModeVelocity,
                  TrackingController, simulate)
from ddmr.sim.disturbances import Disturbances

PAPER = ("PID kp=95 ki=65 kd=2.55", "SMC alpha=300 phi=0.0")
CASES = [(Disturbances(), None), (Disturbances(), Payload(mass_kg=1.0, time_s=5.0)),
         (Disturbances(encoder_counts_per_rev=4096), None), (Disturbances(delay_samples=1), None)]


def score(velocity):
    errs, sats = [], []
    for dist, payload in CASES:
        r = simulate(Plant(), TrackingController(velocity=velocity), SineThenLine(),
                     payload=payload, disturbances=dist)
        errs.append(r["position_error"][r.t_s >= 10.0].max())
        sats.append(np.mean(np.maximum(abs(r["u_R"]), abs(r["u_L"])) >= 12.0 * (1 - 1e-9)))
    return max(errs), max(sats)


if __name__ == "__main__":
    pid = []
    for kp, ki, kd in itertools.product([10, 20, 40, 95], [30, 65], [0.0, 0.05, 0.25, 2.55]):
        g = PIDGains(kp=kp, ki=ki, kd=kd)
        pid.append((*score(PIDVelocity(linear=g, angular=g)), f"PID kp={kp} ki={ki} kd={kd}"))
    smc = []
    for alpha, phi in itertools.product([30, 100, 300], [0.0, 0.2, 1.0, 5.0]):
        v = SlidingModeVelocity(alpha_v=alpha, alpha_w=alpha, boundary_layer_v=phi, boundary_layer_w=phi)
        smc.append((*score(v), f"SMC alpha={alpha} phi={phi}"))
    for rows in (pid, smc):
        for err, sat, label in sorted(rows)[:6] + [r for r in rows if r[2] in PAPER]:
            print(f"{label:>28}: worst max error after 10 s {err:.5f} m, worst saturated fraction {sat:.2f}")
        print()
