"""Tasks, limits and priority levels: ``QPController.step(q, v_prev, tasks=..., limits=...)``.

References are computed here, independently of the controller: the closed form ``dls_step`` on
the Jacobian the test takes from the robot and the error it forms with scipy; the classical
null-space projection; the test's own limit checker on the commanded samples.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_q
from scipy.spatial.transform import Rotation

import qpik
from qpik import ControllerConfig, QPController, StepStatus, dls_step
from qpik.controller import DLSController
from qpik.limits import Limit, LimitRows, LinearLimit
from qpik.tasks import (
    DampingTask,
    ManipulabilityTask,
    OrientationTask,
    PoseTask,
    PositionTask,
    PostureTask,
    TaskRows,
)

SOLVERS = qpik.available_solvers()
LOOSE = {"v_max": 1e4, "a_max": 1e9}  # no bound can be active in one step from rest
LAM = 0.01  # [m]


def _pose_error(target: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """``[p* − p; rotvec(R* Rᵀ)]``, written out here for the reference."""
    rot = Rotation.from_matrix(target[:3, :3]) * Rotation.from_matrix(pose[:3, :3]).inv()
    return np.concatenate([target[:3, 3] - pose[:3, 3], rot.as_rotvec()])


def _nearby_pose(robot, q: np.ndarray, rng: np.random.Generator) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The pose at ``q`` moved by ~2 cm and ~0.1 rad: a target near the arm."""
    t = robot.pose(q).copy()
    t[:3, 3] += rng.normal(size=3) * 0.02
    t[:3, :3] = Rotation.from_rotvec(rng.normal(size=3) * 0.1).as_matrix() @ t[:3, :3]
    return t


# ---------------------------------------------------------------- (a) one level = closed form
@pytest.mark.parametrize("solver", SOLVERS)
def test_one_task_one_level_equals_the_closed_form(solver: str) -> None:
    rng = np.random.default_rng(101)
    worst = 0.0
    arm = qpik.robots.paper_arm()
    panda = qpik.robots.panda()
    for robot in (arm, panda):
        ctrl = QPController(robot, ControllerConfig(solver=solver, damping=LAM, limits=LOOSE))
        for _ in range(3):
            q = random_q(robot, rng, margin=0.3)
            if robot is arm:
                target = robot.position(q) + rng.normal(size=3) * 0.01
                task = PositionTask(target, gain=2.0)
                J, u = robot.jacobian(q), 2.0 * (target - robot.position(q))
            else:
                target = _nearby_pose(robot, q, rng)
                task = PoseTask(target, gain=2.0)
                J, u = robot.pose_jacobian(q), 2.0 * _pose_error(target, robot.pose(q))
            res = ctrl.step(q, np.zeros(robot.n), tasks=[task])
            assert res.status is StepStatus.OPTIMAL, res.message
            worst = max(worst, float(np.abs(res.v - dls_step(J, u, LAM)).max()))
    assert worst <= 1e-6, f"{solver}: max |v_qp − v_dls| = {worst:.3e} rad/s"


def test_u_form_is_a_position_task_plus_the_manipulability_term() -> None:
    robot = qpik.robots.paper_arm()
    rng = np.random.default_rng(7)
    ctrl = QPController(robot, ControllerConfig(nullspace_gain=50.0, damping=LAM))
    for _ in range(5):
        q = random_q(robot, rng, margin=0.2)
        v_prev = rng.uniform(-0.5, 0.5, robot.n)
        u = rng.normal(size=3) * 0.1  # [m/s], bounds often active
        target = robot.position(q) + u / 4.0  # PositionTask(gain 4 /s) commands u
        tasks = [PositionTask(target, gain=4.0), ManipulabilityTask(50.0)]
        a, b = ctrl.step(q, v_prev, u), ctrl.step(q, v_prev, tasks=tasks)
        # same QP; the hot path (a) forms it in another order: DIRECT_TOL of test_hotpath
        np.testing.assert_allclose(b.v, a.v, atol=1e-9)
        assert b.status is a.status


def test_dls_controller_takes_one_weighted_level() -> None:
    robot = qpik.robots.panda()
    rng = np.random.default_rng(3)
    q = random_q(robot, rng, margin=0.3)
    target = _nearby_pose(robot, q, rng)
    w = np.array([1.0, 1.0, 1.0, 0.25, 0.25, 0.25])  # [1/(m/s)², 1/(rad/s)²]
    task = PoseTask(target, gain=3.0, orientation_weight=0.25)
    res = DLSController(robot, ControllerConfig(damping=LAM)).step(q, np.zeros(7), tasks=[task])
    s = np.sqrt(w)
    J, u = robot.pose_jacobian(q), 3.0 * _pose_error(target, robot.pose(q))
    np.testing.assert_allclose(res.v, dls_step(s[:, None] * J, s * u, LAM), atol=1e-12)
    with pytest.raises(qpik.InvalidInputError, match="one weighted level"):
        DLSController(robot).step(q, np.zeros(7), tasks=[[task], [DampingTask()]])


# ---------------------------------------------------------------- (b) strict levels
def _panda_state(rng: np.random.Generator, k: int):  # type: ignore[no-untyped-def]
    """Even k: at rest (no bound active); odd k: moving fast toward a far target."""
    robot = qpik.robots.panda()
    q = random_q(robot, rng, margin=0.3)
    if k % 2 == 0:
        return q, np.zeros(7), _nearby_pose(robot, q, rng)
    v_prev = rng.uniform(-0.8, 0.8, 7) * robot.limits.v_max
    t = robot.pose(q).copy()
    t[:3, 3] += rng.normal(size=3) * 0.3
    return q, v_prev, t


@pytest.mark.parametrize("solver", SOLVERS)
def test_strict_levels_are_unchanged_by_the_levels_below(solver: str) -> None:
    robot = qpik.robots.panda()
    rng = np.random.default_rng(202)
    home = 0.5 * (robot.limits.q_min + robot.limits.q_max)
    cfg = ControllerConfig(solver=solver)
    n_active = 0
    for k in range(6):
        q, v_prev, target = _panda_state(rng, k)
        # pose > posture > damping, and position > partial posture > damping (room below)
        for top, posture in [
            (PoseTask(target, gain=5.0), PostureTask(home, gain=2.0)),
            (PositionTask(target[:3, 3], gain=5.0), PostureTask(home, 2.0, [1, 1, 0, 0, 0, 0, 0])),
        ]:
            levels = [[top], [posture], [DampingTask()]]
            results = [
                QPController(robot, cfg).step(q, v_prev, tasks=levels[:m]) for m in (1, 2, 3)
            ]
            for res in results:
                assert res.status is not StepStatus.FALLBACK, res.message
                assert res.box.contains(res.v, 1e-12)
            n_active += bool(results[0].active.any())
            top_rows = top.compute(robot, q).jacobian
            w_half = np.sqrt(posture.weight)
            for res in results[1:]:
                np.testing.assert_allclose(top_rows @ res.v, top_rows @ results[0].v, atol=1e-6)
                np.testing.assert_allclose(res.levels[0].achieved, top_rows @ res.v, atol=1e-12)
            np.testing.assert_allclose(
                w_half * results[2].v, w_half * results[1].v, atol=1e-6, err_msg="posture"
            )
            assert [r.levels_solved for r in results] == [1, 2, 3]
    assert n_active >= 4  # the odd states really had bounds active


def test_strict_levels_without_bounds_are_the_null_space_projection() -> None:
    panda = qpik.robots.panda()
    robot = panda.with_limits(panda.limits.with_overrides(v_max=1e3, a_max=1e9))
    rng = np.random.default_rng(5)
    q = random_q(robot, rng, margin=0.3)
    home = 0.5 * (robot.limits.q_min + robot.limits.q_max)
    target = robot.position(q) + np.array([0.01, -0.02, 0.015])
    res = QPController(robot).step(
        q, np.zeros(7), tasks=[[PositionTask(target, 3.0)], [PostureTask(home, 2.0)]]
    )
    J = robot.jacobian(q)
    pinv = np.linalg.pinv(J)
    u = 3.0 * (target - robot.position(q))
    expected = pinv @ u + (np.eye(7) - pinv @ J) @ (2.0 * (home - q))
    # ε = 1e-5 m on level 1 shifts v by ~‖u‖ ε²/σ_min³ (σ_min ≳ 0.1 m here): ≲ 1e-8 rad/s
    np.testing.assert_allclose(res.v, expected, atol=1e-6)


# ---------------------------------------------------------------- (c) closed loop
def test_pose_regulation_closed_loop_converges_within_the_limits() -> None:
    robot = qpik.robots.panda()
    lim = robot.limits
    dt = 1e-3  # [s]
    rng = np.random.default_rng(33)
    home = 0.5 * (lim.q_min + lim.q_max)
    q = home + rng.uniform(-0.3, 0.3, 7)
    goal = robot.pose(home + rng.uniform(-0.4, 0.4, 7))  # reachable by construction
    ctrl = QPController(robot, ControllerConfig(dt=dt))
    levels = [[PoseTask(goal, gain=10.0)], [PostureTask(home, gain=1.0)]]
    v = np.zeros(7)
    violations = 0
    for _ in range(2500):
        res = ctrl.step(q, v, tasks=levels)
        violations += int(np.sum(np.abs(res.v) > lim.v_max * (1 + 1e-12)))
        violations += int(np.sum(np.abs(res.v - v) > lim.a_max * dt * (1 + 1e-9)))
        v = res.v
        q = q + v * dt
        violations += int(np.sum((q > lim.q_max + 1e-12) | (q < lim.q_min - 1e-12)))
    e = _pose_error(goal, robot.pose(q))
    assert violations == 0
    assert np.linalg.norm(e[:3]) < 1e-4, e  # [m]
    assert np.linalg.norm(e[3:]) < 1e-3, e  # [rad]


# ---------------------------------------------------------------- (d) pose Jacobian
@pytest.mark.parametrize("which", ["panda", "offset"])
def test_pose_jacobian_matches_finite_differences(which: str, custom_chain) -> None:  # type: ignore[no-untyped-def]
    robot = qpik.robots.panda() if which == "panda" else custom_chain
    rng = np.random.default_rng(44)
    h = 1e-6  # [rad]: truncation ~h² and rounding ~ε/h, both ≲ 1e-9
    for _ in range(4):
        q = random_q(robot, rng)
        J = robot.pose_jacobian(q)
        np.testing.assert_array_equal(robot.pose(q), robot.transform(q))
        np.testing.assert_allclose(robot.pose(q)[:3, 3], robot.position(q), atol=0)
        for i in range(robot.n):
            dq = np.zeros(robot.n)
            dq[i] = h
            tp, tm = robot.pose(q + dq), robot.pose(q - dq)
            lin = (tp[:3, 3] - tm[:3, 3]) / (2 * h)
            ang = Rotation.from_matrix(tp[:3, :3] @ tm[:3, :3].T).as_rotvec() / (2 * h)
            np.testing.assert_allclose(J[:3, i], lin, atol=1e-8)
            np.testing.assert_allclose(J[3:, i], ang, atol=1e-8)


# ---------------------------------------------------------------- (e) user tasks and limits
class JointSpeedTask:
    """A user's own task (no base class): joint ``i`` at ``speed`` [rad/s]."""

    def __init__(self, i: int, speed: float) -> None:
        self.i, self.speed = i, speed

    def compute(self, robot, q):  # type: ignore[no-untyped-def]
        row = np.zeros((1, robot.n))
        row[0, self.i] = 1.0
        return TaskRows(row, np.array([self.speed]), np.ones(1))


class SpeedCap(Limit):
    """A user's own limit: ``v_i ≤ cap``."""

    def __init__(self, i: int, cap: float) -> None:
        self.i, self.cap = i, cap

    def compute(self, robot, q, dt):  # type: ignore[no-untyped-def]
        g = np.zeros((1, robot.n))
        g[0, self.i] = 1.0
        return LimitRows(g, np.array([self.cap]))


@pytest.mark.parametrize("solver", SOLVERS)
def test_user_task_and_limit_work_unchanged(solver: str) -> None:
    robot = qpik.robots.paper_arm(v_max=1e3, a_max=1e9)
    q = np.array([0.3, 0.6, -0.4, 0.5, 0.2])
    target = robot.position(q) + np.array([0.005, 0.0, -0.005])
    tasks = [PositionTask(target, 2.0), JointSpeedTask(0, 0.3)]
    ctrl = QPController(robot, ControllerConfig(solver=solver, damping=LAM))
    res = ctrl.step(q, np.zeros(5), tasks=tasks)
    e0 = np.eye(5)[:1]
    J = np.vstack([robot.jacobian(q), e0])
    u = np.concatenate([2.0 * (target - robot.position(q)), [0.3]])
    np.testing.assert_allclose(res.v, dls_step(J, u, LAM), atol=1e-6)
    capped = ctrl.step(q, np.zeros(5), tasks=tasks, limits=[SpeedCap(0, 0.1)])
    assert res.v[0] > 0.2 and capped.v[0] <= 0.1 + 1e-7
    plane = LinearLimit(np.eye(5)[:1], [0.1])
    np.testing.assert_allclose(
        ctrl.step(q, np.zeros(5), tasks=tasks, limits=[plane]).v, capped.v, atol=1e-6
    )


def test_scalable_feedforward_of_a_pose_task_slows_along_its_direction() -> None:
    robot = qpik.robots.panda()
    q = 0.5 * (robot.limits.q_min + robot.limits.q_max)
    twist = np.array([1.0, -0.5, 0.3, 0.0, 0.0, 0.0]) * 5.0  # [m/s]: far beyond the box
    task = PoseTask(robot.pose(q), gain=0.0, scalable=twist)
    res = QPController(robot).step(q, np.zeros(7), tasks=[task])
    achieved = robot.pose_jacobian(q) @ res.v
    assert 0.0 < res.scale < 0.1 and res.status is StepStatus.BOUND_LIMITED
    cos = achieved @ twist / (np.linalg.norm(achieved) * np.linalg.norm(twist))
    assert cos > 0.999  # the direction is kept (miss ≈ μ‖u_s‖ relative, μ = 1e-5)
    np.testing.assert_allclose(res.levels[0].commanded, res.scale * twist, atol=1e-12)


# ---------------------------------------------------------------- (f) bad input
def test_bad_tasks_raise_before_any_state_change() -> None:
    robot = qpik.robots.panda()
    q, v0 = 0.5 * (robot.limits.q_min + robot.limits.q_max), np.zeros(7)
    good = [[PoseTask(robot.pose(q + 0.05), 2.0)], [PostureTask(q, 1.0)]]
    ctrl, ref = QPController(robot), QPController(robot)
    first = ctrl.step(q, v0, tasks=good)
    ref.step(q, v0, tasks=good)

    class WrongShape:
        def compute(self, robot, q):  # type: ignore[no-untyped-def]
            return TaskRows(np.zeros((3, robot.n + 1)), np.zeros(3), np.ones(3))

    reflection = np.diag([1.0, 1.0, -1.0])
    bad_calls = [
        ({"tasks": [WrongShape()]}, r"tasks\[0\] \(WrongShape\): jacobian must have shape"),
        ({"tasks": [[good[0][0]], good[1][0]]}, "mixes levels"),
        ({"tasks": good[0][0]}, "must be a list"),
        ({"tasks": [[ManipulabilityTask(1.0)], [DampingTask()]]}, "belongs to the last level"),
        ({"tasks": [PostureTask(np.zeros(5))]}, r"PostureTask.target must have shape \(7,\)"),
        ({"tasks": [PoseTask(robot.pose(q))], "u": np.zeros(3)}, r"together with \['u'\]"),
        ({"tasks": [PoseTask(robot.pose(q))], "limits": [object()]}, r"limits\[0\] must be"),
    ]
    for kwargs, match in bad_calls:
        with pytest.raises(qpik.InvalidInputError, match=match):
            ctrl.step(q, first.v, **kwargs)
    with pytest.raises(qpik.InvalidInputError, match=r"PoseTask.target must be a finite \(4, 4\)"):
        PoseTask(np.full((4, 4), np.nan))
    with pytest.raises(qpik.InvalidInputError, match=r"PositionTask\.target must be finite"):
        PositionTask([0.1, np.nan, 0.2])
    with pytest.raises(qpik.InvalidInputError, match=r"must be a rotation .*det = -1"):
        OrientationTask(reflection)
    with pytest.raises(qpik.InvalidInputError, match="must be a rotation"):
        PoseTask(np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(qpik.InvalidInputError, match=r"PoseTask.scalable must have shape \(6,\)"):
        PoseTask(robot.pose(q), scalable=np.zeros(3))
    with pytest.raises(qpik.InvalidInputError, match=r"PositionTask\.weight must be >= 0"):
        PositionTask(np.zeros(3), weight=[1.0, -1.0, 1.0])
    with pytest.raises(qpik.InvalidInputError, match="first level only"):
        ctrl.step(
            q, first.v, tasks=[[good[0][0]], [PositionTask(np.zeros(3), scalable=np.ones(3))]]
        )
    # the failed calls changed nothing: the next step equals that of an untouched controller
    np.testing.assert_array_equal(
        ctrl.step(q, first.v, tasks=good).v, ref.step(q, first.v, tasks=good).v
    )


def test_orientation_error_keeps_the_shorter_rotation() -> None:
    robot = qpik.robots.panda()
    q = 0.5 * (robot.limits.q_min + robot.limits.q_max)
    r = robot.pose(q)[:3, :3]
    axis = np.array([0.0, 0.6, 0.8])
    for angle in (0.5, np.pi - 1e-3, np.pi + 1e-3):  # past π the shorter way is the other side
        target = Rotation.from_rotvec(angle * axis).as_matrix() @ r
        e = OrientationTask(target).error(robot, q)
        short = angle if angle <= np.pi else angle - 2 * np.pi
        np.testing.assert_allclose(e, short * axis, atol=1e-9)
