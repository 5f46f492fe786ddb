"""A run simulated in segments (to report progress) is bit for bit the run in one call."""

import numpy as np
import pytest

from ddmr.scenario import build, load_scenario
from ddmr.sim import engine

from pathlib import Path

TEMPLATE = Path(__file__).resolve().parents[2] / "src" / "ddmr" / "scenarios" / "paper_payload_smc.toml"


@pytest.mark.parametrize("overrides", [
    ["simulation.duration_s=9"],
    ['simulation.mode="sampled"', "simulation.duration_s=9", "disturbances.control_delay_samples=3",
     "disturbances.encoder.counts_per_rev=2048", "disturbances.noise.x_m=0.01",
     "disturbances.noise.omega_rad_s=0.05"],
    # a run that diverges: the torque-plant omega loop far above its sampled stability limit
    ['simulation.mode="sampled"', 'actuator.kind="torque"', "actuator.torque_limit_nm=1e6",
     'controller.velocity_loop="pid"', "controller.pid.kp=200", "controller.pid.ki=0",
     "controller.pid.kd=0", "simulation.duration_s=9"],
], ids=["continuous", "sampled-delay-encoder-noise", "diverging"])
def test_segments_give_the_same_bits(overrides, monkeypatch):
    spec = build(load_scenario(TEMPLATE, overrides))
    whole = spec.simulate()
    monkeypatch.setattr(engine, "_PROGRESS_SAMPLES", 777)      # segments that split every feature
    calls = []
    parts = spec.simulate(progress=lambda done, total: calls.append((done, total)))
    assert whole.status == parts.status
    assert whole.signals.keys() == parts.signals.keys()
    for name in whole.signals:
        assert np.array_equal(whole[name], parts[name], equal_nan=True), name
    n = len(whole.t_s)
    assert [d for d, _ in calls] == [*range(777, n, 777), n][:len(calls)] and calls[-1][0] == n
    assert len(calls) == -(-n // 777) or not whole.ok
