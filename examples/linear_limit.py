"""A user constraint row: the tool must stay below a ceiling while it is pulled above it.

``qpik.limits.LinearLimit(G, h)`` adds rows ``G v ≤ h`` to the step's joint box. With the
plane ``z ≤ z_max`` and the tool's Jacobian row ``J_z``, the row ``J_z v ≤ K_c (z_max − z)``
lets the gap shrink at most at the rate ``K_c`` [1/s], so the tool slows down smoothly as it
nears the plane (a row ``(z_max − z)/dt`` would ask it to stop within one step, which the
acceleration bound cannot do: the QP becomes infeasible). The target is 20 mm above the
plane: the tool slides to the point of the plane nearest the target.
Headless; prints the highest tool height over the ceiling and the final error in the plane.
Run: ``python examples/linear_limit.py`` (``QPIK_EXAMPLE_QUICK=1``: a shorter run).
"""

import os

import numpy as np

import qpik
from qpik.limits import LinearLimit
from qpik.tasks import PositionTask

DT = 1e-3  # control period [s]
K_C = 10.0  # approach rate of the plane [1/s]
STEPS = 800 if os.environ.get("QPIK_EXAMPLE_QUICK") else 3000  # [1]


def main() -> None:
    robot = qpik.robots.paper_arm()  # |q̇| <= 1 rad/s, |q̈| <= 10 rad/s²
    ctrl = qpik.QPController(robot, qpik.ControllerConfig(dt=DT))
    q, v = np.full(robot.n, 0.5), np.zeros(robot.n)  # [rad], [rad/s]
    x0 = robot.position(q)  # [m]
    z_max = x0[2] + 0.005  # the ceiling, 5 mm above the start [m]
    target = x0 + np.array([0.01, 0.01, 0.025])  # 20 mm above the ceiling [m]
    task = PositionTask(target, gain=10.0)
    highest = -np.inf  # largest z − z_max [m]
    for _ in range(STEPS):
        x, jac = robot.position_and_jacobian(q)
        ceiling = LinearLimit(jac[2:3], [K_C * (z_max - x[2])])  # J_z v <= K_c (z_max − z)
        res = ctrl.step(q, v, tasks=[task], limits=[ceiling])
        v, q = res.v, q + res.v * DT
        highest = max(highest, float(robot.position(q)[2] - z_max))
    x = robot.position(q)
    print(f"highest over the ceiling: {highest:.3e} m")
    print(f"error in the plane: {np.linalg.norm((target - x)[:2]) * 1e3:.4f} mm")
    print(f"height below the ceiling: {(z_max - x[2]) * 1e3:.4f} mm")
    print(f"status: {res.status.value}")


if __name__ == "__main__":
    main()
