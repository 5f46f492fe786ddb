"""A payload with a footprint and a sideways offset (issue 22, item 9), against references
independent of the code: the parallel-axis theorem by hand, energy conservation with the
motors off, momentum conservation across a landing from rest, and the mirror symmetry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ddmr.model.dynamics import generalized_inertias, inertia_matrix, kinetic_energy_j
from ddmr.model.params import Payload, RobotParams
from ddmr.model.plant import IdealTorque, Plant
from ddmr.sim.engine import payload_phases, replay

ROBOT = RobotParams(chassis_mass_kg=50.0, wheel_mass_kg=2.0, chassis_inertia_kgm2=4.0, wheel_inertia_axle_kgm2=0.02,
                    wheel_inertia_diameter_kgm2=0.01, wheel_radius_m=0.1, half_track_m=0.3, com_offset_m=0.05)


def test_a_pallet_adds_its_footprint_and_its_offsets_by_the_parallel_axis_theorem():
    """100 kg, 1.2 m x 0.8 m, 0.2 m ahead and 0.1 m to the left of the chassis' centre: the yaw
    inertia about C is each body's own plus m r² (by hand, about C directly)."""
    m_p, l, w, dx, dy = 100.0, 1.2, 0.8, 0.2, 0.1
    i_p = m_p * (l * l + w * w) / 12.0
    loaded = ROBOT.with_payload(m_p, dx, dy, i_p)
    d = ROBOT.com_offset_m
    # about C: chassis I_c + m_c d², payload i_p + m_p ((d + dx)² + dy²), wheels as before
    by_hand = (ROBOT.chassis_inertia_kgm2 + ROBOT.chassis_mass_kg * d ** 2 + i_p + m_p * ((d + dx) ** 2 + dy ** 2)
               + 2 * ROBOT.wheel_mass_kg * ROBOT.half_track_m ** 2 + 2 * ROBOT.wheel_inertia_diameter_kgm2)
    assert loaded.yaw_inertia_kgm2 == pytest.approx(by_hand, rel=1e-12)
    assert loaded.chassis_mass_kg == 150.0
    assert loaded.com_offset_m == pytest.approx((50 * d + 100 * (d + dx)) / 150, rel=1e-12)
    assert loaded.com_lateral_offset_m == pytest.approx(100 * dy / 150, rel=1e-12)
    # a point payload (the paper's) adds no inertia of its own
    assert ROBOT.with_payload(m_p).yaw_inertia_kgm2 < loaded.yaw_inertia_kgm2 - i_p


@pytest.mark.parametrize("dy", [0.0, 0.15, -0.3])
def test_with_the_motors_off_the_kinetic_energy_is_conserved(dy):
    """Zero wheel torque: E = ½ M_v v² − m_c d_y v ω + ½ M_ω ω² stays (the constraint forces do
    no work), however the centre of mass sits."""
    robot = ROBOT.with_payload(80.0, 0.3, dy, 5.0)
    plant = Plant(robot=robot, actuator=IdealTorque())
    t = np.linspace(0.0, 5.0, 51)
    x = replay(plant, t, np.zeros((51, 2)), initial_state=[0, 0, 0, 1.0, 0.8], max_step_s=1e-3)
    e = kinetic_energy_j(x[:, 3], x[:, 4], robot)
    np.testing.assert_allclose(e, e[0], rtol=1e-9)
    if dy:
        assert np.ptp(x[:, 3]) > 1e-3                  # the coupling does trade v for ω


def test_mirror_symmetry_of_a_payload_to_one_side():
    """A payload to the left with torques (τ_R, τ_L) is the mirror image of one to the right
    with (τ_L, τ_R): y, θ, ω change sign, x and v do not."""
    left = Plant(robot=ROBOT.with_payload(60.0, 0.1, 0.2, 2.0), actuator=IdealTorque(torque_limit_nm=50.0))
    right = Plant(robot=ROBOT.with_payload(60.0, 0.1, -0.2, 2.0), actuator=IdealTorque(torque_limit_nm=50.0))
    t = np.linspace(0.0, 3.0, 31)
    u = np.c_[10 + 5 * np.sin(3 * t), 4 - 3 * np.cos(2 * t)]
    a = replay(left, t, u, max_step_s=1e-3)
    b = replay(right, t, u[:, ::-1], max_step_s=1e-3)
    np.testing.assert_allclose(a[:, [0, 3]], b[:, [0, 3]], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a[:, [1, 2, 4]], -b[:, [1, 2, 4]], rtol=1e-12, atol=1e-12)


def test_a_sideways_payload_landing_from_rest_conserves_the_generalized_momentum():
    """M (v, ω) before the landing equals M' (v⁺, ω⁺) after: the velocities mix."""
    plant = Plant(robot=ROBOT, actuator=IdealTorque())
    pay = Payload(mass_kg=100.0, time_s=1.0, offset_m=0.3, lateral_offset_m=0.25, inertia_kgm2=8.0, landing="at_rest")
    steps, plants, jumps = payload_phases(plant, [pay], 0.01)
    j = np.array(jumps[1]).reshape(2, 2)
    q = np.array([1.2, 0.5])
    m0 = np.array(inertia_matrix(plants[0].robot))
    m1 = np.array(inertia_matrix(plants[1].robot))
    np.testing.assert_allclose(m1 @ (j @ q), m0 @ q, rtol=1e-12)
    assert j[0, 1] != 0.0 and j[1, 0] != 0.0
    # an inelastic impact loses energy, never gains it
    assert kinetic_energy_j(*(j @ q), plants[1].robot) < kinetic_energy_j(*q, plants[0].robot)
    # on the axis, the old ratios M/M'
    steps, plants, jumps = payload_phases(plant, [Payload(mass_kg=100.0, time_s=1.0, landing="at_rest")], 0.01)
    mv0, mw0 = generalized_inertias(plants[0].robot)
    mv1, mw1 = generalized_inertias(plants[1].robot)
    assert jumps[1] == [mv0 / mv1, 0.0, 0.0, mw0 / mw1]


def test_scenario_payload_footprint_and_offsets(tmp_path):
    """The scenario keys reach the plant: footprint_m gives m (l² + w²)/12; both at once is refused."""
    from ddmr.scenario.load import ScenarioError, validate_data
    base = {"disturbances": {"payload": [{"mass_kg": 100.0, "time_s": 5.0, "offset_m": 0.2,
                                          "lateral_offset_m": -0.1, "footprint_m": [1.2, 0.8]}]}}
    s = validate_data(base)
    p = s.disturbances.runtime(0).payloads[0]
    assert p.inertia_kgm2 == pytest.approx(100.0 * (1.44 + 0.64) / 12)
    assert p.lateral_offset_m == -0.1
    both = {"disturbances": {"payload": [{"mass_kg": 1.0, "time_s": 5.0, "inertia_kgm2": 1.0,
                                          "footprint_m": [1.0, 1.0]}]}}
    with pytest.raises(ScenarioError, match="inertia_kgm2 or footprint_m"):
        validate_data(both)
    assert math.isfinite(p.inertia_kgm2)
