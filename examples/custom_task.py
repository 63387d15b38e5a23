"""A task of your own: any object with ``compute(robot, q)`` returning ``qpik.tasks.TaskRows``.

``HeightTask`` drives only the tool's height: one row ``J_z`` (the third row of the position
Jacobian) with the command ``u = K (z* − z)`` [m/s]. It runs at the first priority level, and
a posture task holding ``q_home`` uses the arm's remaining freedom at the second.
Headless; prints the final height error and the posture error left by the first level.
Run: ``python examples/custom_task.py`` (``QPIK_EXAMPLE_QUICK=1``: a shorter run).
"""

import os
from dataclasses import dataclass

import numpy as np

import qpik
from qpik.tasks import PostureTask, TaskRows

DT = 1e-3  # control period [s]
STEPS = 1000 if os.environ.get("QPIK_EXAMPLE_QUICK") else 2000  # [1]


@dataclass(frozen=True)
class HeightTask:
    """The tool's height ``z`` to ``z_target`` [m] at the rate ``gain`` [1/s]."""

    z_target: float
    gain: float = 10.0

    def compute(self, robot, q: np.ndarray) -> TaskRows:
        x, jac = robot.position_and_jacobian(q)  # (3,) [m], (3, n) [m/rad]
        u = np.array([self.gain * (self.z_target - x[2])])  # (1,) [m/s]
        return TaskRows(jacobian=jac[2:3], velocity=u, weight=np.ones(1))


def main() -> None:
    robot = qpik.robots.paper_arm()  # |q̇| <= 1 rad/s, |q̈| <= 10 rad/s²
    ctrl = qpik.QPController(robot, qpik.ControllerConfig(dt=DT))
    q_home = np.full(robot.n, 0.5)  # [rad]
    q, v = q_home.copy(), np.zeros(robot.n)
    x0 = robot.position(q)  # [m]
    levels = [[HeightTask(x0[2] - 0.02)], [PostureTask(q_home, gain=1.0)]]  # 20 mm down
    for _ in range(STEPS):
        res = ctrl.step(q, v, tasks=levels)
        v, q = res.v, q + res.v * DT
    x = robot.position(q)
    print(f"height error: {abs(x[2] - (x0[2] - 0.02)) * 1e3:.5f} mm")
    print(f"posture error: {np.linalg.norm(q - q_home):.4f} rad")
    print(f"status: {res.status.value}")


if __name__ == "__main__":
    main()
