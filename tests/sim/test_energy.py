"""The energies are states of the plant's ODE (issue 10, item 1): checked against a fine-step
replay of the run's own held voltages, and against the power balance of the motors.

Power balance of one armature (SPEC §1.3, η = 1, no friction, K_t = K_b):
``u i = R_a i² + d/dt(½ L_a i²) + K_b N ω_j i`` and ``Σ_j K_t N i_j ω_j = Σ_j τ_j ω_j``
is the power into the body, ``d/dt(½ M_v v² + ½ M_ω ω²)`` (the ``m_c d`` terms do no
work). So ``E = Q + ΔKE + Δ(½ L_a Σ i²)`` exactly, where ``E = ∫ Σ u_j i_j`` and
``Q = ∫ Σ R_a i_j²``.
"""

import numpy as np
import pytest

from ddmr import Plant, replay
from ddmr.analysis.metrics import run_metrics
from ddmr.analysis.reproduce import CONTINUOUS, SAMPLED_1KHZ, load_paper_scenario
from ddmr.scenario import build, validate_data

USER_ROBOT = {  # the 3 kg, 24 V robot of issue 10
    "robot": {"chassis_mass_kg": 3.0, "wheel_radius_m": 0.05, "half_track_m": 0.15, "com_offset_m": 0.02},
    "motors": {"armature_resistance_ohm": 4.0, "armature_inductance_h": 1.5e-3, "torque_constant_nm_a": 0.035,
               "back_emf_constant_v_s_rad": 0.035, "gear_ratio": 19.0, "supply_voltage_v": 24.0},
    "trajectory": {"kind": "circle", "radius_m": 1.0, "speed_m_s": 0.5},
    "controller": {"pid": {"kp": 20.0, "ki": 65.0, "kd": 0.05}},
}


def _run(scenario):
    spec = build(scenario)
    return spec, spec.simulate()


def _fine_replay_energy(plant, t, u, fine=20):
    """``∫ Σ u_j i_j`` and ``∫ Σ R_a i_j²`` of the held inputs ``u`` (row k held on
    [t_k, t_{k+1})), replayed open loop at ``fine`` steps per sample (the trapezoid rule on
    the fine grid, where ``u`` is constant and ``i`` smooth), and the states at the samples."""
    n = len(t)
    period = t[1] - t[0]
    tf = t[0] + np.arange((n - 1) * fine + 1) * (period / fine)
    uf = np.repeat(u[:-1], fine, axis=0)
    uf = np.vstack([uf, u[-1:]])
    states = replay(plant, tf, uf, max_step_s=period / fine)
    i = states[:, 5:7]
    copper = plant.motor.armature_resistance_ohm * np.sum(i * i, axis=1)
    # within each hold the input is constant: integrate the fine pieces [t_m, t_m+1] with u[m]
    dt = np.diff(tf)
    energy = np.sum(0.5 * dt * (np.sum(uf[:-1] * i[:-1], axis=1) + np.sum(uf[:-1] * i[1:], axis=1)))
    loss = np.sum(0.5 * dt * (copper[:-1] + copper[1:]))
    return energy, loss, states[::fine]


@pytest.mark.parametrize("case", ["paper-pid-1kHz", "paper-smc-1kHz", "user-robot-1kHz"])
def test_energy_equals_a_fine_step_replay_of_the_held_voltages(case):
    if case == "user-robot-1kHz":
        s = validate_data({**USER_ROBOT, "simulation": {"duration_s": 4.0, "mode": "sampled"}})
    else:
        loop = case.split("-")[1]
        s = load_paper_scenario("nominal", loop, "paper", SAMPLED_1KHZ, extra=("simulation.duration_s=4.0",))
    spec, r = _run(s)
    assert r.ok
    u = np.column_stack([r["u_R"], r["u_L"]])        # the held (saturated) voltages
    energy, loss, states = _fine_replay_energy(spec.plant, r.t_s, u)
    # the replay reproduces the run (the same plant, inputs held the same way)
    assert np.max(np.abs(states[:, 0] - r["x"])) < 1e-6 and np.max(np.abs(states[:, 1] - r["y"])) < 1e-6
    m = run_metrics(r)
    assert m["electrical_energy_j"] == pytest.approx(energy, rel=1e-3)
    assert m["copper_loss_j"] == pytest.approx(loss, rel=1e-3)
    # the old estimate, u and i at the samples by the trapezoid rule, is biased here
    if case == "paper-pid-1kHz":
        sampled = np.trapezoid(r["u_R"] * r["i_R"] + r["u_L"] * r["i_L"], r.t_s)
        assert abs(sampled - energy) > 0.2 * abs(energy)


def _balance(spec, r):
    p = spec.plant.consts()
    ke = 0.5 * p.M_v * r["v"] ** 2 + 0.5 * p.M_w * r["omega"] ** 2
    el = 0.5 * p.L_a * (r["i_R"] ** 2 + r["i_L"] ** 2)
    return r["electrical_energy"][-1], r["copper_loss"][-1], ke[-1] - ke[0], el[-1] - el[0]


@pytest.mark.parametrize("loop, setting, extra", [
    ("pid", SAMPLED_1KHZ, ()), ("pid", CONTINUOUS, ()), ("smc", SAMPLED_1KHZ, ()),
    ("smc", CONTINUOUS, ("controller.smc.boundary_layer_v=1.0", "controller.smc.boundary_layer_w=1.0")),
], ids=["pid-sampled", "pid-continuous", "smc-sampled", "smc-continuous-boundary-layer"])
def test_the_motors_power_balance_closes(loop, setting, extra):
    spec, r = _run(load_paper_scenario("nominal", loop, "tuned", setting, extra=extra))
    energy, copper, d_kinetic, d_inductive = _balance(spec, r)
    assert energy > copper > 0
    # exact up to RK4's error on this quadratic invariant: held inputs are smooth within each
    # step (sampled: ~3e-6 left); a controller evaluated at every stage (continuous) leaves ~3e-5
    rel = 2e-5 if setting is SAMPLED_1KHZ else 1e-4
    assert energy == pytest.approx(copper + d_kinetic + d_inductive, rel=rel)


@pytest.mark.parametrize("loop", ["pid", "smc"])
@pytest.mark.parametrize("scenario", ["nominal", "payload"])
def test_a_saturated_chattering_motor_never_gives_back_net_energy(loop, scenario):
    # the paper's gains at 1 kHz: the wheels sit at ±12 V (issue 10 found -110.8 J reported)
    spec, r = _run(load_paper_scenario(scenario, loop, "paper", SAMPLED_1KHZ))
    energy, copper, d_kinetic, d_inductive = _balance(spec, r)
    m = run_metrics(r)
    assert m["electrical_energy_j"] == energy > 0
    # drawn energy covers the copper loss, less what the robot's motion and fields gave back
    assert energy >= copper - max(0.0, -d_kinetic) - max(0.0, -d_inductive) - 1e-9 * copper
    assert m["supply_saturated_fraction"] > 0.5


def test_ideal_torque_drives_have_no_electrical_energy():
    spec, r = _run(validate_data({"actuator": {"kind": "torque"}, "simulation": {"duration_s": 1.0}}))
    m = run_metrics(r)
    assert m["electrical_energy_j"] is None and m["copper_loss_j"] is None
    assert "electrical_energy" in r.signals and np.all(r["electrical_energy"] == 0.0)


def test_the_fine_replay_reference_itself_closes_the_power_balance():
    # the reference above, checked on its own: 6 V held from rest for 1 s, the energy drawn
    # equals the copper loss plus the kinetic and magnetic energy stored
    plant = Plant()
    t = np.linspace(0.0, 1.0, 1001)
    u = np.full((t.size, 2), 6.0)
    energy, loss, states = _fine_replay_energy(plant, t, u, fine=40)
    p = plant.consts()
    v, i = states[-1, 3], states[-1, 5:7]
    kinetic = 0.5 * p.M_v * v * v
    inductive = 0.5 * p.L_a * float(np.sum(i * i))
    assert energy == pytest.approx(loss + kinetic + inductive, rel=1e-6)
