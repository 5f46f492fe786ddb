"""Metrics against hand-computed values on synthetic signals."""

import math

import numpy as np
import pytest

from ddmr.analysis.metrics import capture_time_s, run_metrics
from ddmr.model.plant import Plant
from ddmr.sim.result import SimResult, Status


def _fake_result(t, **signals):
    base = dict(e_x=np.zeros_like(t), e_y=np.zeros_like(t), e_theta=np.zeros_like(t),
                position_error=np.zeros_like(t), tau_R=np.zeros_like(t), tau_L=np.zeros_like(t),
                u_R=np.zeros_like(t), u_L=np.zeros_like(t))
    base.update(signals)
    return SimResult(t_s=t, signals=base, status=Status.OK, meta=dict(plant=Plant()))


def test_error_integrals_match_closed_forms():
    # e(t) = t on [0, 2]: IAE = 2, ISE = 8/3, ITAE = ∫t² = 8/3, max = 2, RMS = sqrt(mean(t²))
    t = np.linspace(0.0, 2.0, 20001)
    m = run_metrics(_fake_result(t, e_x=t.copy()))
    assert m["e_x_iae"] == pytest.approx(2.0, rel=1e-8)
    assert m["e_x_ise"] == pytest.approx(8 / 3, rel=1e-7)
    assert m["e_x_itae"] == pytest.approx(8 / 3, rel=1e-7)
    assert m["e_x_max"] == 2.0
    assert m["e_x_rms"] == pytest.approx(math.sqrt(4 / 3), rel=1e-4)
    assert m["e_y_iae"] == 0.0
    assert m["electrical_energy_j"] is None      # no power signal: ideal-torque style


def test_torque_and_energy_metrics():
    t = np.linspace(0.0, 1.0, 10001)
    tau = np.sin(2 * np.pi * t)
    power = np.full_like(t, 3.0)
    m = run_metrics(_fake_result(t, tau_R=tau, tau_L=-2 * tau, power=power))
    assert m["tau_R_peak_nm"] == pytest.approx(1.0, rel=1e-6)
    assert m["tau_L_peak_nm"] == pytest.approx(2.0, rel=1e-6)
    assert m["tau_R_rms_nm"] == pytest.approx(1 / math.sqrt(2), rel=1e-3)
    assert m["electrical_energy_j"] == pytest.approx(3.0, rel=1e-12)


def test_capture_time():
    t = np.arange(6.0)
    assert capture_time_s(t, np.array([0.3, 0.01, 0.2, 0.04, 0.0, 0.01])) == 3.0
    assert capture_time_s(t, np.full(6, 0.01)) == 0.0
    assert capture_time_s(t, np.array([0.0, 0, 0, 0, 0, 0.06])) is None


def test_max_error_after_10s():
    t = np.linspace(0, 20, 2001)
    pe = np.where(t < 10, 1.0, 0.02)
    pe[-1] = 0.03
    assert run_metrics(_fake_result(t, position_error=pe))["max_position_error_after_10s_m"] == 0.03
