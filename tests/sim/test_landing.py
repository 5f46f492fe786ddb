"""A payload dropped from rest (issue 10, item 9): momentum conserved through the impact.

The reference is an independent impulse computation in full coordinates: the robot as
rigid bodies (chassis with its centre of mass ahead of the axle, two wheels that spin and
sit at ±L, the payload a point mass), generalized velocities ``q̇ = (ẋ, ẏ, θ̇, φ̇_R, φ̇_L)``
of the axle midpoint and the wheel angles, and the three velocity constraints (no lateral
slip, rolling of each wheel) ``A(θ) q̇ = 0``. A perfectly inelastic landing from rest is

    (M_robot + M_payload) q̇⁺ − M_robot q̇⁻ = Aᵀ λ,      A q̇⁺ = 0

(the ground's impulses λ act along the constraints; the motors' torques are finite), a
linear system solved with numpy. Nothing of ddmr's reduced model enters it.
"""

import math

import numpy as np
import pytest

from ddmr import Payload, Plant, RobotParams
from ddmr.scenario import build, validate_data
from ddmr.sim.engine import payload_phases


def _point_mass_matrix(m, a, b, theta):
    """Mass matrix (5, 5) of a point mass ``m`` at body coordinates ``(a, b)`` from C."""
    c, s = math.cos(theta), math.sin(theta)
    # its velocity is J q̇ with J = d(position)/d(x, y, θ, φ_R, φ_L)
    jac = np.array([[1.0, 0.0, -a * s - b * c, 0.0, 0.0],
                    [0.0, 1.0, a * c - b * s, 0.0, 0.0]])
    return m * jac.T @ jac


def _robot_mass_matrix(r: RobotParams, theta, payload=None):
    m = _point_mass_matrix(r.chassis_mass_kg, r.com_offset_m, 0.0, theta)
    m[2, 2] += r.chassis_inertia_kgm2
    for side in (+1, -1):                      # wheels: mass at ±L, spin about the axle, yaw about a diameter
        m += _point_mass_matrix(r.wheel_mass_kg, 0.0, side * r.half_track_m, theta)
        m[2, 2] += r.wheel_inertia_diameter_kgm2
    m[3, 3] += r.wheel_inertia_axle_kgm2
    m[4, 4] += r.wheel_inertia_axle_kgm2
    return m


def _constraints(r: RobotParams, theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[-s, c, 0.0, 0.0, 0.0],                                      # no lateral slip
                     [c, s, r.half_track_m, -r.wheel_radius_m, 0.0],              # right wheel rolls
                     [c, s, -r.half_track_m, 0.0, -r.wheel_radius_m]])            # left wheel rolls


def _impact(r: RobotParams, mass_kg, offset_m, v, omega, theta, lateral_m=0.0, inertia=0.0):
    """(v⁺, ω⁺) after a payload lands from rest ``offset_m`` ahead of the chassis' CoM and
    ``lateral_m`` to its left, with its own yaw inertia ``inertia``."""
    qd = np.array([v * math.cos(theta), v * math.sin(theta), omega,
                   (v + r.half_track_m * omega) / r.wheel_radius_m, (v - r.half_track_m * omega) / r.wheel_radius_m])
    m_before = _robot_mass_matrix(r, theta)
    m_after = m_before + _point_mass_matrix(mass_kg, r.com_offset_m + offset_m, lateral_m, theta)
    m_after[2, 2] += inertia
    a = _constraints(r, theta)
    kkt = np.block([[m_after, -a.T], [a, np.zeros((3, 3))]])
    sol = np.linalg.solve(kkt, np.concatenate([m_before @ qd, np.zeros(3)]))
    after = sol[:5]
    return after[0] * math.cos(theta) + after[1] * math.sin(theta), after[2]


@pytest.mark.parametrize("mass_kg, offset_m, lateral_m, inertia", [
    (1.0, 0.0, 0.0, 0.0), (6.0, 0.0, 0.0, 0.0), (0.5, 0.07, 0.0, 0.0), (2.0, -0.1, 0.0, 0.0),
    (4.0, 0.05, 0.12, 0.0), (3.0, -0.08, -0.2, 0.05)])
def test_the_velocity_jump_is_the_full_coordinate_impulse_solution(mass_kg, offset_m, lateral_m, inertia):
    """The landing of the reduced model against the impact solved in all five coordinates
    (x, y, θ, φ_R, φ_L) with the three constraints as impulses (a KKT system)."""
    robot = RobotParams(chassis_mass_kg=3.0, wheel_radius_m=0.05, half_track_m=0.15, com_offset_m=0.02)
    plant = Plant(robot=robot)
    _, plants, jumps = payload_phases(plant, [Payload(mass_kg=mass_kg, time_s=1.0, offset_m=offset_m,
                                                       lateral_offset_m=lateral_m, inertia_kgm2=inertia,
                                                       landing="at_rest")], 1e-3)
    v, omega, theta = 0.8, -1.3, 0.4
    v_ref, omega_ref = _impact(robot, mass_kg, offset_m, v, omega, theta, lateral_m, inertia)
    j = jumps[1]
    assert j[0] * v + j[1] * omega == pytest.approx(v_ref, rel=1e-12)
    assert j[2] * v + j[3] * omega == pytest.approx(omega_ref, rel=1e-12)
    # an inelastic impact loses kinetic energy
    from ddmr.model.dynamics import kinetic_energy_j
    assert kinetic_energy_j(v_ref, omega_ref, plants[1].robot) < kinetic_energy_j(v, omega, plants[0].robot)


def test_payloads_landing_together_compose():
    plant = Plant()
    both = [Payload(mass_kg=1.0, time_s=2.0, landing="at_rest"), Payload(mass_kg=0.5, time_s=2.0, landing="at_rest")]
    one = [Payload(mass_kg=1.5, time_s=2.0, landing="at_rest")]
    assert np.allclose(payload_phases(plant, both, 1e-3)[2][1], payload_phases(plant, one, 1e-3)[2][1], rtol=1e-14)
    moving = [Payload(mass_kg=1.0, time_s=2.0)]
    assert payload_phases(plant, moving, 1e-3)[2] == [[1.0, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 1.0]]


@pytest.mark.parametrize("mode", ["sampled", "continuous"])
def test_in_a_run_the_robot_slows_by_the_momentum_ratio_at_the_landing(mode):
    base = {"robot": {"chassis_mass_kg": 3.0, "wheel_radius_m": 0.05, "half_track_m": 0.15, "com_offset_m": 0.02},
            "motors": {"supply_voltage_v": 24.0}, "controller": {"pid": {"kp": 20.0, "ki": 65.0, "kd": 0.05}},
            "simulation": {"duration_s": 4.0, "mode": mode}}
    runs = {}
    for landing in ("with_robot", "at_rest"):
        doc = {**base, "disturbances": {"payload": [{"mass_kg": 6.0, "time_s": 2.0, "landing": landing}]}}
        spec = build(validate_data(doc))
        runs[landing] = spec, spec.simulate()
    (spec, moving), (_, rest) = runs["with_robot"], runs["at_rest"]
    k = int(np.searchsorted(moving.t_s, 2.0 - 1e-9))
    # identical up to the landing; at it, the state of the one dropped from rest is scaled
    for name in ("x", "y", "theta", "v", "omega", "i_R", "i_L"):
        assert np.array_equal(moving[name][:k], rest[name][:k]), name
    before = spec.plant.consts()
    after = spec.plant.with_payload(6.0).consts()
    assert rest["v"][k] == moving["v"][k] * (before.M_v / after.M_v)
    assert rest["omega"][k] == moving["omega"][k] * (before.M_w / after.M_w)
    assert rest["v"][k] < 0.4 * moving["v"][k]             # 6 kg on a ~3.3 kg robot: it shows
    assert rest.meta["landing_steps"] == (k,)
