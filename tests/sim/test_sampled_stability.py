"""The 1 kHz sampled PID loop against an independent linear analysis (SPEC §4).

SPEC §4 says that with the paper's PID gains, a 1 kHz sampled controller and a 5 ms
derivative filter, the linearised ω loop is unstable (spectral radius ≈ 1.6), and that
K_d ≤ 0.4 makes it converge. Here the spectral radius is computed from the motor and body
equations alone (exact zero-order-hold discretisation with a matrix exponential, forward
Euler for the PID's states, as documented in ddmr.control.pid), and the engine is held to
it: a tiny yaw-rate perturbation on a straight line must grow (or decay) per sample at
that rate.
"""

import numpy as np
import pytest
from scipy.linalg import expm

from ddmr import Backstepping, Line, PIDGains, PIDVelocity, Plant, TrackingController, simulate
from ddmr.model import MotorParams, RobotParams, generalized_inertias

T = 1e-3
TAU_D = 0.005


def omega_loop_matrix(kp, ki, kd, v=1.0):
    """One-sample map of the linearised ω loop about straight motion at speed v [m/s],
    on X = (ω, i_R − i_L, I_ω, z_ω), from SPEC §1.2-1.3 directly."""
    r, m = RobotParams(), MotorParams()
    _, M_w = generalized_inertias(r, m)
    k_tau, k_e = m.gear_ratio * m.torque_constant_nm_a, m.gear_ratio * m.back_emf_constant_v_s_rad
    R, L, R_a, L_a = r.wheel_radius_m, r.half_track_m, m.armature_resistance_ohm, m.armature_inductance_h
    # x = (ω, i_R − i_L); input u_2 = u_R − u_L
    A = np.array([[-r.chassis_mass_kg * r.com_offset_m * v / M_w, L * k_tau / (R * M_w)],
                  [-2 * k_e * L / (R * L_a), -R_a / L_a]])
    B = np.array([[0.0], [1.0 / L_a]])
    E = expm(np.block([[A, B], [np.zeros((1, 3))]]) * T)
    Ad, Bd = E[:2, :2], E[:2, 2:]
    # closed loop on X = (ω, i_Δ, I, z) with e = ω_c − ω, ω_c held at 0 (inner loop only)
    c_u = np.array([-kp - kd / TAU_D, 0.0, 1.0, -kd / TAU_D])
    F = np.zeros((4, 4))
    F[:2, :2] = Ad
    F[:2] += Bd @ c_u[None, :]
    F[2] = [-T * ki, 0.0, 1.0, 0.0]
    F[3] = [-T / TAU_D, 0.0, 0.0, 1.0 - T / TAU_D]
    return F


def omega_loop_spectral_radius(kp, ki, kd, v=1.0):
    return float(max(abs(np.linalg.eigvals(omega_loop_matrix(kp, ki, kd, v)))))


def test_spec_numbers():
    # SPEC §4: ≈ 1.6 with the paper's gains; K_d ≤ 0.4 "converges" (here 0.4 is marginal, 1.02)
    assert omega_loop_spectral_radius(95, 65, 2.55) == pytest.approx(1.6, abs=0.1)
    assert omega_loop_spectral_radius(95, 65, 0.25) < 1.0


@pytest.mark.parametrize("kd", [2.55, 1.0, 0.25])
def test_engine_follows_the_linearised_sampled_loop(kd):
    """A 1e-12 rad/s yaw-rate perturbation on a straight line, sampled PID at 1 kHz: the
    engine's ω_k must follow (F^k X_0)_ω of the independent linear model for 30 samples
    (up to 2e6-fold growth at K_d = 2.55). The outer loop is switched off with negligible
    k1..k3 so that only the inner ω loop acts, as in the analysis."""
    g = PIDGains(kp=95.0, ki=65.0, kd=kd)
    ctrl = TrackingController(kinematic=Backstepping(k1=1e-9, k2=1e-9, k3=1e-9),
                              velocity=PIDVelocity(linear=g, angular=g, derivative_filter_s=TAU_D))
    delta, n = 1e-12, 30
    r = simulate(Plant(), ctrl, Line(speed_m_s=1.0), duration_s=n * T, control_period_s=T,
                 substeps=8, initial_state=[0.0, 0.0, 0.0, 1.0, delta, 0.0, 0.0])
    assert np.max(np.abs(r["u_R"] - r["u_L"])) < 1e-3        # far from the 12 V limit: linear
    F = omega_loop_matrix(95.0, 65.0, kd)
    x = np.array([delta, 0.0, 0.0, -delta])                  # z_0 = e_0 = −δ (no derivative kick)
    predicted = []
    for _ in range(n + 1):
        predicted.append(x[0])
        x = F @ x
    predicted = np.array(predicted)
    # Measured 2e-4 to 8e-4: RK4 at 0.125 ms plus the speed drifting 3 % from the v = 1 m/s
    # of the linearisation while the v loop settles. 3e-3 keeps a margin, and a wrong term
    # in the plant or the PID (e.g. the filter update one sample late) is off by > 10 %.
    assert np.max(np.abs(r["omega"] - predicted)) / np.max(np.abs(predicted)) < 3e-3
    if omega_loop_spectral_radius(95.0, 65.0, kd) > 1.0:
        assert np.max(np.abs(r["omega"][-4:])) > 100 * delta
