"""The scalar RK4 step (the one the batch engine vectorises) against the generic
Butcher-tableau step: the same operations in the same order, so the same bits."""

import numba
import numpy as np

from ddmr.model.plant import N_STATE, DCMotors, IdealTorque, Plant, plant_rk4_step
from ddmr.model.params import MotorParams, RobotParams
from ddmr.sim.engine import plant_step
from ddmr.sim.integrators import get_integrator


@numba.njit
def _both(states, inputs, pc, h, a, b):
    out = np.empty((states.shape[0], 2, N_STATE))
    stages = np.empty((b.shape[0], N_STATE))
    tmp = np.empty(N_STATE)
    for i in range(states.shape[0]):
        s = states[i]
        r = plant_rk4_step((s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], s[9]),
                           inputs[i, 0], inputs[i, 1], pc, h)
        for j in range(N_STATE):
            out[i, 0, j] = r[j]
        g = s.copy()
        plant_step(g, inputs[i], pc, h, a, b, stages, tmp)
        out[i, 1] = g
    return out


def test_scalar_rk4_is_the_tableau_rk4_bit_for_bit():
    rng = np.random.default_rng(3)
    states = rng.normal(size=(2000, N_STATE)) * [1, 1, 4, 1, 5, 3, 3, 1, 10, 10]
    inputs = rng.normal(scale=15.0, size=(2000, 2))      # beyond U_max: saturation included
    tab = get_integrator("rk4")
    for plant in (Plant(), Plant(actuator=IdealTorque()),
                  Plant(robot=RobotParams(chassis_mass_kg=3.0), actuator=DCMotors(motor=MotorParams(gear_ratio=10.0)))):
        for h in (2.5e-4, 1e-3):
            out = _both(states, inputs, plant.consts(), h, tab.a, tab.b)
            assert np.array_equal(out[:, 0], out[:, 1])
            assert not np.array_equal(out[:, 0], states)
