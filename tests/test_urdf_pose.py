"""Pose tasks on a URDF arm: the closed-form equivalence for every solver, and regulation.

* One level, one ``PoseTask`` with ``W = I`` and no active bound: the QP equals
  ``dls_step(J, u, λ, z)`` with the (6, n) pose Jacobian (docs/design.md §4, §10), to 1e-6 rad/s.
* A pose > posture closed loop on the 7-DOF example URDF arm converges to 0.1 mm and 1e-3 rad
  while an independent checker counts no sample over a joint limit.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import joint_limit_violations
from scipy.spatial.transform import Rotation

from qpik import ControllerConfig, QPController, StepStatus, dls_step
from qpik.robots import example_arm7
from qpik.solvers import available_solvers
from qpik.tasks import PoseTask, PostureTask
from qpik.tasks.pose import pose_error

SOLVERS = [
    s
    for s in ("daqp", "osqp", "proxqp", "quadprog", "clarabel", "piqp")
    if s in available_solvers()
]
ROBOT = example_arm7()
Q0 = np.array([0.3, 0.5, -0.2, -1.2, 0.3, 0.8, 0.1])  # [rad], away from singularities


def _target(q: np.ndarray, shift: list[float], turn: list[float]) -> np.ndarray:
    """The tool pose at ``q`` moved by ``shift`` [m] and turned by the rotation vector ``turn``."""
    t = ROBOT.pose(q)
    t[:3, 3] += shift
    t[:3, :3] = Rotation.from_rotvec(turn).as_matrix() @ t[:3, :3]
    return t


@pytest.mark.parametrize("solver", SOLVERS)
def test_single_pose_task_equals_the_closed_form(solver: str) -> None:
    lam = 0.01  # [m]
    ctrl = QPController(ROBOT, ControllerConfig(solver=solver, damping=lam, dt=1e-3))
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(10):
        q = Q0 + rng.normal(size=7) * 0.2
        task = PoseTask(_target(q, list(rng.normal(size=3) * 1e-3), [0.0, 0.0, 1e-3]), gain=1.0)
        jac = ROBOT.pose_jacobian(q)
        u = pose_error(task.target, ROBOT.pose(q))  # gain 1: u = e
        expected = dls_step(jac, u, lam, np.zeros(7))
        # moving at the expected command already: the acceleration box is centred on it
        res = ctrl.step(q, expected, tasks=[task])
        if res.status is StepStatus.OPTIMAL:
            np.testing.assert_allclose(res.v, expected, rtol=0, atol=1e-6)
            checked += 1
    assert checked >= 8


def test_pose_over_posture_regulation_converges_within_the_limits() -> None:
    dt = 1e-3  # [s]
    # the arm has a jerk limit (example_arm7: 1000 rad/s³): enforce it, from the previous
    # acceleration, as a user's loop would
    ctrl = QPController(ROBOT, ControllerConfig(solver="daqp", dt=dt, use_jerk=True))
    target = _target(Q0, [0.06, -0.04, 0.03], [0.2, -0.1, 0.3])
    levels = [[PoseTask(target, gain=8.0)], [PostureTask(Q0.copy(), gain=1.0)]]
    q, v, a = Q0.copy(), np.zeros(7), np.zeros(7)
    qs, vs = [q.copy()], []
    for _ in range(2500):  # 2.5 s
        res = ctrl.step(q, v, tasks=levels, a_prev=a)
        a = (res.v - v) / dt
        v = res.v
        q = q + v * dt
        qs.append(q.copy())
        vs.append(v.copy())
    e = pose_error(target, ROBOT.pose(q))
    assert np.linalg.norm(e[:3]) < 1e-4  # [m]
    assert np.linalg.norm(e[3:]) < 1e-3  # [rad]
    over = joint_limit_violations(np.array(qs), np.array(vs), ROBOT.limits, dt)
    assert all(count == 0 for count in over.values()), over
