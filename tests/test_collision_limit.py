"""CollisionLimit in the closed loop: the discrete-step damper holds the margin at 1 kHz, a
moving obstacle pushes the arm away, rows that cannot be met are relaxed (never the box), on
the compiled and the numpy path; the pair rules and the errors of bad geometry."""

from __future__ import annotations

import numpy as np
import pytest

from qpik import ControllerConfig, QPController, hotpath
from qpik.collision.geometry import RobotGeometry
from qpik.collision.obstacles import Obstacle
from qpik.collision.shapes import GeometryError, Plane, Sphere, translation
from qpik.limits import CollisionLimit
from qpik.limits.collision import self_pairs
from qpik.robots import example_arm7
from qpik.step import StepStatus
from qpik.tasks import PoseTask, PostureTask

DT = 1e-3
Q0 = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0])


def _arm():
    robot = example_arm7()
    return robot, RobotGeometry.capsule_chain(robot, 0.05)


def _run(robot, lim, target, steps, move=None, compiled=True):
    ctl = QPController(robot, ControllerConfig(dt=DT))
    q, v = Q0.copy(), np.zeros(robot.n)
    worst, statuses = np.inf, set()
    for k in range(steps):
        if move is not None:
            move(k)
        res = ctl.step(q, v, tasks=[[PoseTask(target, gain=5.0)], [PostureTask(Q0)]], limits=[lim])
        assert np.all(np.isfinite(res.v)) and res.box.contains(res.v, 1e-9)
        statuses.add(res.status)
        v = res.v
        q = q + v * DT
        worst = min(worst, lim.min_distance(q))
    return q, worst, statuses


@pytest.mark.parametrize("compiled", [True, False])
def test_static_ball_margin_holds_at_1khz(monkeypatch, compiled) -> None:
    """The target lies inside the ball: the arm stops at d_min (to 0.1 mm), no closer."""
    monkeypatch.setattr(hotpath, "ENABLED", compiled)
    robot, geom = _arm()
    ball = Obstacle(Sphere(0.08), translation(0.45, 0.0, 0.55), name="ball")
    table = Obstacle(Plane(), name="table")
    lim = CollisionLimit(geom, [ball, table], rng=np.random.default_rng(0))
    target = robot.pose(Q0).copy()
    target[:3, 3] = [0.45, 0.0, 0.55]  # the ball's centre
    q, worst, _ = _run(robot, lim, target, 1500)
    assert worst >= lim.d_min - 1e-4
    assert lim.min_distance(q) <= lim.d_min + 5e-3  # it did press against the margin


def test_moving_ball_pushes_the_arm_away() -> None:
    robot, geom = _arm()
    tip = robot.pose(Q0)[:3, 3]
    start = tip + np.array([0.25, 0.0, 0.0])
    ball = Obstacle(Sphere(0.06), translation(*start), name="ball")
    lim = CollisionLimit(geom, [ball], d_min=0.02, rng=np.random.default_rng(0))
    speed = np.array([-0.15, 0.0, 0.0])  # [m/s] toward the arm that holds its pose

    def move(k: int) -> None:
        ball.move(translation(*(start + speed * DT * (k + 1))), dt=DT)  # velocity from poses

    q, worst, _ = _run(robot, lim, robot.pose(Q0), 1500, move)
    assert worst >= lim.d_min - 1e-3
    assert np.linalg.norm(q - Q0) > 0.1  # it gave way
    np.testing.assert_allclose(ball.twist[:3], speed, atol=1e-9)


def test_rows_that_cannot_be_met_are_relaxed_never_the_box() -> None:
    """A ball rushing at 3 m/s into a braking arm: no command meets the rows inside the box;
    the step relaxes them, says so, and stays finite and inside the box."""
    robot, geom = _arm()
    tip = robot.pose(Q0)[:3, 3]
    at = translation(*(tip + np.array([0.09, 0.0, 0.0])))
    ball = Obstacle(Sphere(0.06), at, [-3.0, 0.0, 0.0], name="ball")
    lim = CollisionLimit(geom, [ball], self_collision=False)
    ctl = QPController(robot, ControllerConfig(dt=DT))
    res = ctl.step(Q0, np.zeros(7), tasks=[PoseTask(robot.pose(Q0))], limits=[lim])
    assert res.status is StepStatus.RELAXED
    assert res.relaxation > 0.1 and "relaxed" in res.message
    assert res.box.contains(res.v, 0.0) and np.all(np.isfinite(res.v))
    # the command is the least-violating one: the arm moves away from the ball at the box edge
    rows = lim.compute(robot, Q0, DT)
    assert np.max(rows.G @ res.v - rows.h) <= res.relaxation + 1e-6


def test_self_pairs_drop_adjacent_and_always_colliding() -> None:
    robot = example_arm7()
    # body 2's origin (z = 0.36 m) is on the axes of joints 1 and 2, so it never moves: a
    # 0.4 m sphere there always overlaps a 0.05 m sphere at the base's origin
    geom = RobotGeometry.from_links(
        robot,
        {"base_link": Sphere(0.05), "link2": Sphere(0.4), "link3": Sphere(0.03),
         "link7": Sphere(0.03)},
    )  # fmt: skip
    pairs = self_pairs(geom, np.random.default_rng(1), samples=100)
    names = {(geom.colliders[i].link, geom.colliders[j].link) for i, j in pairs}
    assert ("base_link", "link2") not in names  # always in contact
    assert ("link2", "link3") not in names  # adjacent bodies
    assert ("base_link", "link7") in names  # apart at q = 0, in contact only sometimes
    assert ("base_link", "link3") in names


def test_bad_parameters_and_pairs_are_named() -> None:
    robot, geom = _arm()
    ball = Obstacle(Sphere(0.1), name="ball")
    with pytest.raises(GeometryError, match=r"'link9'.*valid names"):
        CollisionLimit(geom, [ball], pairs=[("link9", "ball")])
    with pytest.raises(GeometryError, match="d_influence"):
        CollisionLimit(geom, [ball], d_min=0.1, d_influence=0.05, self_collision=False)
    with pytest.raises(GeometryError, match="needs rng"):
        CollisionLimit(geom, [ball])
    with pytest.raises(GeometryError, match="two obstacles"):
        CollisionLimit(geom, [ball, Obstacle(Plane(), name="t")], pairs=[("ball", "t")])
    with pytest.raises(GeometryError, match="plane is an obstacle"):
        RobotGeometry.from_links(robot, {3: Plane()})


class _Broken:
    """A solver that always raises (the step's QP fails)."""

    name = "broken"

    def reset(self) -> None:
        pass

    def solve(self, qp):  # type: ignore[no-untyped-def]
        raise RuntimeError("broken on purpose")


def test_solver_failure_falls_back_to_a_point_that_meets_the_rows() -> None:
    """With collision rows the fallback is the phase-1 point (or the braking point), which
    meets the rows, not the closed form, which ignores them."""
    robot, geom = _arm()
    tip = robot.pose(Q0)[:3, 3]
    ball = Obstacle(Sphere(0.06), translation(*(tip + np.array([0.118, 0.0, 0.0]))), name="ball")
    lim = CollisionLimit(geom, [ball], self_collision=False)
    ctl = QPController(robot, ControllerConfig(dt=DT))
    ctl.solver = _Broken()
    v_prev = np.zeros(robot.n)  # d = 8 mm < d_min: the rows ask for more than the box gives
    target = robot.pose(Q0).copy()
    target[:3, 3] = ball.pose[:3, 3]  # the task pulls into the ball
    res = ctl.step(Q0, v_prev, tasks=[PoseTask(target, gain=5.0)], limits=[lim])
    assert res.status is StepStatus.FALLBACK and "broken" in res.message
    assert res.box.contains(res.v, 0.0) and np.all(np.isfinite(res.v))
    rows = lim.compute(robot, Q0, DT)
    assert np.all(rows.G @ res.v <= rows.h + res.relaxation + 1e-6)


def test_drift_along_the_motion_only_lowers_the_bounds() -> None:
    """Given the previous command, a pair whose approach accelerates along the motion brakes
    earlier: its bound is at most the static one; at rest the rows are the static ones."""
    robot, geom = _arm()
    tip = robot.pose(Q0)[:3, 3]
    ball = Obstacle(Sphere(0.06), translation(*(tip + np.array([0.25, 0.0, 0.0]))), name="ball")
    lim = CollisionLimit(geom, [ball], d_influence=10.0, rng=np.random.default_rng(0))  # all
    static = lim.compute(robot, Q0, DT)
    at_rest = lim.compute_with_velocity(robot, Q0, np.zeros(robot.n), DT)
    np.testing.assert_array_equal(at_rest.G, static.G)
    np.testing.assert_array_equal(at_rest.h, static.h)
    v = np.full(robot.n, 1.5)  # a fast swing
    moving = lim.compute_with_velocity(robot, Q0, v, DT)
    np.testing.assert_array_equal(moving.G, static.G)
    assert np.all(moving.h <= static.h + 1e-12) and np.any(moving.h < static.h - 1e-6)
