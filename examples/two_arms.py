"""Two 7-DOF arms 0.8 m apart, facing each other, reach past each other: each arm's
:class:`qpik.limits.CollisionLimit` holds the other's capsules as obstacles, moved every cycle
(velocity from the last two poses). Run: ``python examples/two_arms.py``.
"""

from __future__ import annotations

import numpy as np

from qpik import ControllerConfig, QPController
from qpik.collision import Obstacle, RobotGeometry
from qpik.limits import CollisionLimit
from qpik.robots import TreeChain, example_arm7
from qpik.tasks import PositionTask, PostureTask

DT = 1e-3  # control period [s]


def _arm_at(x: float, yaw: float) -> TreeChain:
    arm = example_arm7()
    base, fixed = np.eye(4), arm.fixed
    base[:2, :2], base[0, 3] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]], x
    fixed[0] = base @ fixed[0]
    return TreeChain(fixed, arm.axis, arm.prismatic, arm.limits, name=f"arm_at_{x:g}")


def main(seconds: float = 3.0) -> tuple[float, list[float]]:
    arms = [_arm_at(0.0, 0.0), _arm_at(0.8, np.pi)]
    geoms = [RobotGeometry.capsule_chain(a, 0.05) for a in arms]
    q = [np.array([0.0, 0.9, 0.0, -1.0, 0.0, 0.8, 0.0]) for _ in arms]
    targets = [np.array([0.55, 0.1, 0.5]), np.array([0.25, -0.1, 0.5])]  # past each other
    others = [[Obstacle(c.shape, p) for c, p in zip(g.colliders, g.place(qi).poses, strict=True)]
              for g, qi in zip(geoms[::-1], q[::-1], strict=True)]  # fmt: skip
    limits = [
        CollisionLimit(g, o, rng=np.random.default_rng(0))
        for g, o in zip(geoms, others, strict=True)
    ]
    ctls = [QPController(a, ControllerConfig(dt=DT)) for a in arms]
    v = [np.zeros(7), np.zeros(7)]
    closest = np.inf  # arm 0's smallest distance to itself and to arm 1
    for _ in range(round(seconds / DT)):
        for k in range(2):
            tasks = [[PositionTask(targets[k], gain=4.0)], [PostureTask(q[k])]]
            v[k] = ctls[k].step(q[k], v[k], tasks=tasks, limits=[limits[k]]).v
        q = [q[k] + v[k] * DT for k in range(2)]
        for k in range(2):  # the other arm's links where they are now, velocity from the poses
            for ob, pose in zip(others[k], geoms[1 - k].place(q[1 - k]).poses, strict=True):
                ob.move(pose, dt=DT)
        closest = min(closest, limits[0].min_distance(q[0]))
    errors = [
        float(np.linalg.norm(a.position(qk) - t)) for a, qk, t in zip(arms, q, targets, strict=True)
    ]
    print(f"closest approach: {closest * 1e3:.3f} mm (own links, other arm; d_min 10 mm)")
    print(f"worst final error: {max(errors) * 1e3:.3f} mm")
    return closest, errors


if __name__ == "__main__":
    main()
