"""Scan the PID derivative gain and the SMC boundary layer at a 1 kHz sampled rate.

Prints, for each setting, the max position error after 10 s and the fraction of samples
with a wheel at the supply limit, nominal and with the 1 kg payload (docs/gains.md).
"""

import numpy as np

from ddmr import (Payload, PIDGains, PIDVelocity, Plant, SineThenLine, SlidingModeVelocity,
                  TrackingController, simulate)


def report(label, velocity):
    cells = []
    for payload in (None, Payload(mass_kg=1.0, time_s=5.0)):
        r = simulate(Plant(), TrackingController(velocity=velocity), SineThenLine(), payload=payload)
        late = r.t_s >= 10.0
        sat = np.mean(np.maximum(abs(r["u_R"]), abs(r["u_L"])) >= 12.0 * (1 - 1e-9))
        cells.append(f"max err>10s {r['position_error'][late].max():.4f} m, saturated {sat:.2f}")
    print(f"{label:>24}: " + " | ".join(cells))


if __name__ == "__main__":
    for kd in (0.1, 0.25, 0.3, 0.4, 1.0, 2.55):
        g = PIDGains(kp=95.0, ki=65.0, kd=kd)
        report(f"PID K_d={kd}", PIDVelocity(linear=g, angular=g))
    for phi in (0.0, 0.05, 0.2, 1.0):
        report(f"SMC phi={phi}", SlidingModeVelocity(boundary_layer_v=phi, boundary_layer_w=phi))
