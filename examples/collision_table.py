"""Reach over a table past a pole: a pose task above a posture task, with collision rows.

The 7-DOF example arm (one 5 cm capsule per link) moves its tool to a pose behind a vertical
pole, above a table; :class:`qpik.limits.CollisionLimit` keeps every link 1 cm from the pole,
the table and itself. Prints the closest approach and the final pose error.
Run: ``python examples/collision_table.py``.
"""

from __future__ import annotations

import numpy as np

from qpik import ControllerConfig, QPController
from qpik.collision import Capsule, Obstacle, Plane, RobotGeometry, translation
from qpik.limits import CollisionLimit
from qpik.robots import example_arm7
from qpik.tasks import PoseTask, PostureTask

DT = 1e-3  # control period [s]


def main(seconds: float = 3.0) -> tuple[float, float]:
    arm = example_arm7()
    q = np.array([0.8, 0.7, 0.0, -1.2, 0.0, 0.9, 0.0])
    target = arm.pose(q).copy()
    target[:3, 3] = [0.45, -0.35, 0.35]  # behind the pole, 0.3 m above the table
    table = Obstacle(Plane(), translation(0.0, 0.0, 0.05), name="table")
    pole = Obstacle(Capsule(0.04, 0.8), translation(0.3, -0.1, 0.45), name="pole")
    limit = CollisionLimit(
        RobotGeometry.capsule_chain(arm, 0.05), [table, pole],
        d_min=0.01, d_influence=0.1, rng=np.random.default_rng(0),
    )  # fmt: skip
    posture = q.copy()
    ctl = QPController(arm, ControllerConfig(dt=DT))
    v, closest = np.zeros(arm.n), np.inf
    tasks = [[PoseTask(target, gain=4.0)], [PostureTask(posture)]]  # pose above posture
    for _ in range(round(seconds / DT)):
        v = ctl.step(q, v, tasks=tasks, limits=[limit]).v
        q = q + v * DT
        closest = min(closest, limit.min_distance(q))
    error = float(np.linalg.norm(arm.pose(q)[:3, 3] - target[:3, 3]))
    print(f"closest approach: {closest * 1e3:.3f} mm (d_min 10 mm)")
    print(f"final error: {error * 1e3:.3f} mm")
    return closest, error


if __name__ == "__main__":
    main()
