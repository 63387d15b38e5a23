"""Strict priority levels: the tool position first, a joint posture second.

The 7-joint example URDF arm moves its tool 0.1 m while a posture task pulls every joint to
zero. The posture can be served only in the null space of the position (level 2 never degrades
level 1); each step's ``res.levels`` reports how well each level was served.
Headless; prints the final position error, the posture error and each level's residual.
Run: ``python examples/strict_levels.py`` (``QPIK_EXAMPLE_QUICK=1``: a shorter run).
"""

import os

import numpy as np

import qpik
from qpik.tasks import PositionTask, PostureTask

DT = 1e-3  # control period [s]
STEPS = 1000 if os.environ.get("QPIK_EXAMPLE_QUICK") else 3000  # [1]


def main() -> None:
    robot = qpik.robots.example_arm7()  # a_max = 10 rad/s², URDF velocity limits
    ctrl = qpik.QPController(robot, qpik.ControllerConfig(dt=DT, solver="daqp"))
    q, v = np.full(robot.n, 0.3), np.zeros(robot.n)  # [rad], [rad/s]
    target = robot.position(q) + np.array([0.05, -0.08, -0.03])  # [m], 0.1 m away
    levels = [
        [PositionTask(target, gain=10.0)],  # level 1: the tool position [m]
        [PostureTask(np.zeros(robot.n), gain=2.0)],  # level 2: all joints to 0 rad
    ]
    peak = 0.0  # largest |v_i| / v_max,i [1]
    for _ in range(STEPS):
        res = ctrl.step(q, v, tasks=levels)
        v, q = res.v, q + res.v * DT
        peak = max(peak, float(np.max(np.abs(v) / robot.limits.v_max)))
    error = float(np.linalg.norm(target - robot.position(q)))
    print(f"position error: {error * 1e3:.4f} mm")
    print(f"posture error: {np.linalg.norm(q):.4f} rad")
    for i, level in enumerate(res.levels, start=1):
        print(f"level {i} residual: {level.residual:.3g}")
    print(f"peak speed / v_max: {peak:.4f}")
    print(f"status: {res.status.value}")


if __name__ == "__main__":
    main()
