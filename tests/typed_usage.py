"""The README's examples as a typed user program: ``mypy`` (``[tool.mypy]`` files) checks it.

Not a test module (pytest collects ``test_*.py`` only): it shows that a user's correct code
type-checks against qpik's annotations (a URDF arm where a robot is expected, a config made
with keywords, tasks, limits, results, the online cold start). It also runs:
``python tests/typed_usage.py`` takes a few seconds.
"""

from __future__ import annotations

import numpy as np

import qpik
from qpik.limits import JointBoxLimit, LinearLimit
from qpik.motion import ColdStart, MotionPhase, MotionStep
from qpik.robots import Robot, UrdfRobot
from qpik.sim.scenario import default_scenario_path
from qpik.tasks import DampingTask, ManipulabilityTask, PoseTask, PositionTask, PostureTask

DT = 1e-3  # [s]


def urdf_pose_and_posture(steps: int) -> np.ndarray:
    """README "Library example": a URDF arm, a moving pose target above a posture task."""
    robot: UrdfRobot = qpik.robots.example_arm7()
    config = qpik.ControllerConfig.from_dict({"solver": "daqp", "dt": DT})
    ctrl = qpik.QPController(robot, config)  # a URDF arm is a Robot
    q, v = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.9, 0.0]), np.zeros(7)  # [rad], [rad/s]
    target = robot.pose(q)  # (4, 4)
    center, r, w = target[:3, 3].copy(), 0.05, np.pi  # [m], [m], [rad/s]
    pose, posture = PoseTask(target, gain=10.0), PostureTask(q, gain=1.0)
    levels = [[pose], [posture]]
    for k in range(steps):
        c, s = np.cos(w * k * DT), np.sin(w * k * DT)
        target[:3, 3] = center + r * np.array([c - 1.0, s, 0.0])
        pose.set_target(target)
        pose.set_feedforward([-r * w * s, r * w * c, 0.0, 0.0, 0.0, 0.0])  # [m/s, rad/s]
        res: qpik.StepResult = ctrl.step(q, v, tasks=levels)
        v, q = res.v, q + res.v * DT
    turned: PoseTask = pose.with_target(robot.pose(q))  # a new task, typed as its class
    posture.set_target(q)
    assert turned is not pose and res.status in set(qpik.StepStatus)
    assert res.levels is None or all(isinstance(r, qpik.LevelReport) for r in res.levels)
    return q


def shipped_files() -> tuple[UrdfRobot, qpik.ControllerConfig]:
    """``from_urdf`` and ``ControllerConfig.from_toml`` on files shipped with qpik (``qpik:``)."""
    robot = qpik.robots.from_urdf("qpik:example_arm7.urdf", tip="tool", a_max=10.0)
    config = qpik.ControllerConfig.from_toml(default_scenario_path(), table="controller")
    return robot, config


def keyword_config_and_u_form(steps: int) -> float:
    """``ControllerConfig(dt=...)``, the paper's ``u`` form, a user constraint row."""
    robot: Robot = qpik.robots.paper_arm()
    ctrl = qpik.QPController(robot, qpik.ControllerConfig(dt=DT, damping=0.01, solver="daqp"))
    dls = qpik.DLSController(robot, qpik.ControllerConfig(dt=DT))
    q, v = np.full(robot.n, 0.5), np.zeros(robot.n)
    G, h = np.eye(robot.n)[:1], np.array([0.5])  # v_0 <= 0.5 rad/s
    u = np.array([0.01, 0.0, 0.0])  # [m/s]
    for _ in range(steps):
        res = ctrl.step(q, v, u, None, limits=[LinearLimit(G, h)])
        box: qpik.JointBox = res.box
        assert np.all(box.lo <= res.v + 1e-9) and np.all(res.v <= box.hi + 1e-9)
        v, q = res.v, q + res.v * DT
    v_dls: np.ndarray = dls.step(q, v, u).v
    return float(np.linalg.norm(v_dls))


def other_tasks(steps: int) -> np.ndarray:
    """The mink/pink table: position, damping, manipulability tasks; the joint box limit."""
    robot = qpik.robots.example_arm7()
    ctrl = qpik.QPController(robot)
    q, v = np.full(7, 0.3), np.zeros(7)
    x0 = robot.position(q)
    box: JointBoxLimit = ctrl.joint_box_limit  # always applied, as box bounds (not a row limit)
    assert box.dt == DT
    tasks = [
        PositionTask(x0 + 0.01, gain=5.0),
        DampingTask(weight=1e-3),
        ManipulabilityTask(gain=0.1),
    ]
    for _ in range(steps):
        v = ctrl.step(q, v, tasks=tasks).v
        q = q + v * DT
    return q


def cold_start_loop(steps: int) -> MotionPhase:
    """README "The cold start in your own control loop"."""
    robot = qpik.robots.paper_arm()
    ctrl = qpik.QPController(robot, qpik.ControllerConfig.from_dict({"dt": DT}))
    move = ColdStart(ctrl, np.array([0.070, 0.030, 0.060]))  # [m]
    q, v = np.full(5, 0.5), np.zeros(5)
    for _ in range(steps):
        step: MotionStep = move.step(q, v)
        v, q = step.v, q + step.v * DT
    return move.phase


def main() -> None:
    """Run every example briefly."""
    print("URDF pose + posture, final q:", urdf_pose_and_posture(200))
    robot, config = shipped_files()
    print("shipped URDF arm and default controller:", robot.name, robot.n, config.dt)
    print("u form, closed-form speed [rad/s]:", keyword_config_and_u_form(50))
    print("other tasks, final q:", other_tasks(50))
    print("cold start phase after 0.3 s:", cold_start_loop(300).value)


if __name__ == "__main__":
    main()
