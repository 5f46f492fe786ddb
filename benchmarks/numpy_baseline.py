"""A straightforward numpy-vectorised batch of the paper's run, as a benchmark baseline.

KBBC + PID on DC motors, sampled controller with zero-order hold, RK4 with ``substeps``
steps per control period, every array operation over all N runs at once. It is written
here, outside the package, only to be timed against the compiled batch engine;
``benchmarks/bench_vs_numpy.py`` first checks that it gives the engine's numbers.
"""

import numpy as np

from ddmr.scenario import RunSpec


def _rhs(s, u, c):
    x, y, th, v, w, ir, il = (s[:, j] for j in range(7))
    wr, wl = (v + c.L * w) / c.R, (v - c.L * w) / c.R
    tr, tl = c.k_tau * ir - c.b * wr, c.k_tau * il - c.b * wl
    ur, ul = np.clip(u[:, 0], -c.u_max, c.u_max), np.clip(u[:, 1], -c.u_max, c.u_max)
    return np.stack([v * np.cos(th), v * np.sin(th), w,
                     (c.m_c_d * w * w + (tr + tl) / c.R) / c.M_v,
                     (-c.m_c_d * w * v + c.L * (tr - tl) / c.R) / c.M_w,
                     (ur - c.R_a * ir - c.k_emf * wr) / c.L_a,
                     (ul - c.R_a * il - c.k_emf * wl) / c.L_a], axis=1)


def run(spec: RunSpec, n_runs: int) -> np.ndarray:
    """Final states (n_runs, 7) of ``n_runs`` copies of ``spec`` (PID, DC motors, one payload)."""
    kw = spec.sim_kwargs
    T, sub = kw["control_period_s"], kw["substeps"]
    n_steps, h = int(round(kw["duration_s"] / T)), T / kw["substeps"]
    cc = spec.controller.consts(spec.nominal_plant, period_s=T)
    pay = spec.disturbances.payloads
    k_pay = int(np.ceil(pay[0].time_s / T - 1e-9)) if pay else n_steps + 1
    c_pre, c_post = spec.plant.consts(), (spec.plant.with_payload(pay[0].mass_kg).consts() if pay else None)
    ref = spec.trajectory.sample(np.arange(n_steps + 1) * T)
    s = np.zeros((n_runs, 7))
    s[:, :5] = kw["initial_state"][:5]

    def kbbc(s, r):
        dx, dy = r[0] - s[:, 0], r[1] - s[:, 1]
        ct, st = np.cos(s[:, 2]), np.sin(s[:, 2])
        ex, ey = ct * dx + st * dy, -st * dx + ct * dy
        eth = np.mod(r[2] - s[:, 2] + np.pi, 2 * np.pi) - np.pi
        return r[3] * np.cos(eth) + cc.k1 * ex, r[4] + cc.k2 * r[3] * ey + cc.k3 * r[3] * np.sin(eth)

    vc, wc = kbbc(s, ref[0])
    integ = np.zeros((n_runs, 2))
    z = np.stack([vc - s[:, 3], wc - s[:, 4]], axis=1)
    kp, ki, kd = np.array([cc.kp_v, cc.kp_w]), np.array([cc.ki_v, cc.ki_w]), np.array([cc.kd_v, cc.kd_w])
    aw = np.array([cc.aw_v, cc.aw_w])
    for k in range(n_steps):
        c = c_post if k >= k_pay else c_pre
        vc, wc = kbbc(s, ref[k])
        e = np.stack([vc - s[:, 3], wc - s[:, 4]], axis=1)
        d = (e - z) / cc.tau_d
        u12 = kp * e + integ + kd * d
        u = np.stack([0.5 * (u12[:, 0] + u12[:, 1]), 0.5 * (u12[:, 0] - u12[:, 1])], axis=1)
        us = np.clip(u, -cc.u_max, cc.u_max)
        sat = np.stack([us[:, 0] + us[:, 1], us[:, 0] - us[:, 1]], axis=1)
        integ = integ + T * (ki * e + aw * (sat - u12))
        z = z + T * d
        for _ in range(sub):
            k1 = _rhs(s, u, c)
            k2 = _rhs(s + 0.5 * h * k1, u, c)
            k3 = _rhs(s + 0.5 * h * k2, u, c)
            k4 = _rhs(s + h * k3, u, c)
            s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s
