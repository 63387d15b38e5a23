"""The MuJoCo plant exposes its servos' time constants, and the physics honours them.

A velocity servo on a joint of inertia ``M`` with gain ``k_v`` is ``M q̈ = k_v (v − q̇)``: a
first-order lag of time constant ``T = M/k_v``. From rest, a step command ``v`` gives
``q̇(t) = v (1 − e^{−t/T})``; the test reads ``T`` from the plant and checks that response in
the simulated physics (a rod turning about the vertical axis: no gravity torque, no coupling).
"""

from __future__ import annotations

import numpy as np
import pytest

from qpik.robots import DHChain, JointLimits

pytest.importorskip("mujoco")

from qpik.sim.plants import MujocoPlant

DT = 1e-3  # [s]


@pytest.mark.parametrize("requested", [5e-3, 2e-2])
def test_a_velocity_servo_is_the_first_order_lag_it_reports(requested: float) -> None:
    rod = DHChain([(0.0, 0.1, 0.0)], JointLimits.create(1, -3.0, 3.0, 1.0, 10.0))
    plant = MujocoPlant(
        rod, DT, substeps=20, noise_std=0.0, gravity=False, servo_time_constant=requested
    )
    T = plant.time_constants
    assert T.shape == (1,) and T[0] == pytest.approx(requested, rel=1e-6)
    plant.reset(np.zeros(1))
    v = 0.2  # [rad/s]
    steps = round(3 * T[0] / DT)
    speed = []
    for _ in range(steps):
        plant.step(np.array([v]))
        speed.append(float(plant.qvel[0]))
    t = DT * np.arange(1, steps + 1)
    expected = v * (1.0 - np.exp(-t / T[0]))
    # implicit integration at h = dt/20 follows the exponential to a few % of v
    assert np.max(np.abs(np.array(speed) - expected)) <= 0.03 * v
    plant.time_constants[0] = 1.0  # a copy: the plant's own stays
    assert plant.time_constants[0] == pytest.approx(requested, rel=1e-6)
