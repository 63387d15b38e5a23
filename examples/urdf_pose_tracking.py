"""URDF pose tracking with a moving target: persistent tasks whose targets move each cycle.

The 7-joint example arm is read from its URDF (``qpik.robots.from_urdf``, the ``qpik[urdf]``
extra). Its tool follows a pose that moves on a 4 cm circle while turning about the vertical,
with a posture task below it. The two tasks are made once; each cycle ``set_target`` and
``set_feedforward`` move the pose task's target in place (no new task per cycle).
Headless; prints the tracking errors after the first second and the peak joint speed.
Run: ``python examples/urdf_pose_tracking.py`` (``QPIK_EXAMPLE_QUICK=1``: a shorter run).
"""

import os
from importlib import resources

import numpy as np
from scipy.spatial.transform import Rotation

import qpik
from qpik.tasks import PoseTask, PostureTask

DT = 1e-3  # control period [s]
DURATION = 1.5 if os.environ.get("QPIK_EXAMPLE_QUICK") else 6.0  # [s]
R, W, SPIN = 0.04, np.pi / 2, 0.2  # circle radius [m], its rate [rad/s], turn rate [rad/s]


def main() -> None:
    urdf = resources.files("qpik") / "data" / "example_arm7.urdf"  # or your own file
    robot = qpik.robots.from_urdf(str(urdf), tip="tool", a_max=10.0)  # a_max [rad/s²]
    ctrl = qpik.QPController(robot, qpik.ControllerConfig(dt=DT, solver="daqp"))
    q, v = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.9, 0.0]), np.zeros(robot.n)  # rad, rad/s
    start = robot.pose(q)  # (4, 4) [m]
    pose, posture = PoseTask(start, gain=20.0), PostureTask(q, gain=1.0)  # made once
    target = start.copy()
    worst, peak = np.zeros(2), 0.0  # [m, rad], largest |v_i| / v_max,i [1]
    for k in range(round(DURATION / DT)):
        t = k * DT
        c, s = np.cos(W * t), np.sin(W * t)
        target[:3, 3] = start[:3, 3] + R * np.array([c - 1.0, s, 0.0])
        target[:3, :3] = Rotation.from_rotvec([0.0, 0.0, SPIN * t]).as_matrix() @ start[:3, :3]
        pose.set_target(target)  # checked and copied into the task
        pose.set_feedforward([-R * W * s, R * W * c, 0.0, 0.0, 0.0, SPIN])  # [m/s, rad/s]
        if t >= 1.0:  # after the start transient
            e = pose.error(robot, q)  # [p* − p; rotvec(R* Rᵀ)] at t [m, rad]
            worst = np.maximum(worst, [np.linalg.norm(e[:3]), np.linalg.norm(e[3:])])
        res = ctrl.step(q, v, tasks=[[pose], [posture]])  # pose above posture
        v, q = res.v, q + res.v * DT
        peak = max(peak, float(np.max(np.abs(v) / robot.limits.v_max)))
    print(f"max position error: {worst[0] * 1e3:.4f} mm")
    print(f"max orientation error: {worst[1]:.2e} rad")
    print(f"peak speed / v_max: {peak:.4f}")
    print(f"status: {res.status.value}")


if __name__ == "__main__":
    main()
