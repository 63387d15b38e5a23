"""CollisionLimit in the closed loop: the discrete-step damper holds the margin at 1 kHz, a
moving obstacle pushes the arm away, rows that cannot be met are relaxed (never the box), on
the compiled and the numpy path; the pair rules and the errors of bad geometry."""

from __future__ import annotations

import numpy as np
import pytest

from qpik import ControllerConfig, QPController, hotpath
from qpik.collision.distance import distance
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
    for bad in (-1, 65, 2.0, True, "4"):
        with pytest.raises(GeometryError, match=r"brake_samples"):
            CollisionLimit(geom, [ball], brake_samples=bad, self_collision=False)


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


def test_moving_adds_braking_path_rows_to_the_static_rows() -> None:
    """At rest the rows are the static ones; given a previous command, the static rows come
    first, then one braking-path row per pair whose closest braking sample is within
    ``d_influence``, and each of those is that sample's distance to first order in the
    command: for a command ``v'`` near ``v``, ``d_min + t (h − G v')`` is the pair's
    distance at the braking path's point of the same time, braking from ``v'``, to
    O(|v' − v|²)."""
    robot, geom = _arm()
    tip = robot.pose(Q0)[:3, 3]
    ball = Obstacle(Sphere(0.06), translation(*(tip + np.array([0.25, 0.0, 0.0]))), name="ball")
    lim = CollisionLimit(geom, [ball], d_influence=10.0, self_collision=False)  # every pair
    static = lim.compute(robot, Q0, DT)
    at_rest = lim.compute_with_velocity(robot, Q0, np.zeros(robot.n), DT)
    np.testing.assert_array_equal(at_rest.G, static.G)
    np.testing.assert_array_equal(at_rest.h, static.h)
    v = np.full(robot.n, 0.8)  # a fast swing
    moving = lim.compute_with_velocity(robot, Q0, v, DT)
    p = static.G.shape[0]
    np.testing.assert_array_equal(moving.G[:p], static.G)
    np.testing.assert_array_equal(moving.h[:p], static.h)
    assert moving.G.shape[0] == p + len(lim.obstacle_pairs)  # d_influence takes them all
    off = CollisionLimit(geom, [ball], d_influence=10.0, self_collision=False, brake_samples=0)
    np.testing.assert_array_equal(off.compute_with_velocity(robot, Q0, v, DT).h, static.h)
    # the first-order claim, on the pair of the last link against the ball, at its sample
    a_max = np.asarray(robot.limits.a_max, dtype=float)
    ramp = lim._ramp(robot.n)
    T = float(np.max(np.abs(v) / a_max))
    last = len(lim.obstacle_pairs) - 1
    i = lim.obstacle_pairs[last][0]

    def pair_d(q: np.ndarray) -> float:
        return distance(geom.colliders[i].shape, geom.place(q).poses[i], ball.shape, ball.pose).d

    def braked(v1: np.ndarray, t: float) -> np.ndarray:  # the braking path's point at time t
        tau = np.minimum(t, np.abs(v1) / a_max)
        return Q0 + v1 * (DT + ramp) + v1 * tau - 0.5 * a_max * np.sign(v1) * tau**2

    times = [f * T for f in (0.25, 0.5, 0.75, 1.0)]
    t_best = times[int(np.argmin([pair_d(braked(v, t)) for t in times]))]
    g, h = moving.G[p + last], moving.h[p + last]
    t_row = DT + ramp + t_best
    rng = np.random.default_rng(3)
    for _ in range(5):
        dv = rng.normal(size=robot.n) * 1e-3
        predicted = lim.d_min + t_row * (h - g @ (v + dv))
        exact = pair_d(braked(v + dv, t_best))
        change = abs(pair_d(braked(v, t_best)) - exact)  # first order in dv
        assert abs(predicted - exact) < 0.05 * change + 1e-8


def test_brake_point_is_each_joints_stop_at_full_deceleration() -> None:
    """At ``frac = 1`` every joint has stopped at ``q + v (dt + c) + v |v| / (2 a_max)`` (its
    stopping distance at ``a_max``), with ``∂q/∂v = dt + c + |v|/a_max``; halfway, a joint
    that stops sooner than ``T/2`` has already stopped, and the slowest joint has covered
    ``v t − a t²/2``."""
    from qpik.compiled import collision_kernels as ck

    q = np.array([0.1, -0.2, 0.3])
    v = np.array([2.0, -0.5, 0.0])
    a = np.array([10.0, 5.0, 8.0])
    dt, c = 1e-3, 5e-3
    qs, D = np.empty(3), np.empty(3)
    t_end = ck.brake_point(q, v, dt, c, a, 1.0, qs, D)
    assert t_end == pytest.approx(dt + c + 0.2)  # T = max(2/10, 0.5/5, 0) = 0.2 s
    np.testing.assert_allclose(qs, q + v * (dt + c) + v * np.abs(v) / (2 * a), atol=1e-15)
    np.testing.assert_allclose(D, dt + c + np.abs(v) / a, atol=1e-15)
    t_half = ck.brake_point(q, v, dt, c, a, 0.5, qs, D)
    assert t_half == pytest.approx(dt + c + 0.1)
    assert qs[1] == pytest.approx(q[1] + v[1] * (dt + c) - 0.5**2 / (2 * 5.0))  # stopped
    assert qs[0] == pytest.approx(q[0] + 2.0 * (dt + c) + 2.0 * 0.1 - 0.5 * 10.0 * 0.1**2)
    assert qs[2] == q[2] and D[2] == pytest.approx(dt + c)


def test_the_braking_path_reads_a_moving_obstacle_where_it_is() -> None:
    """A moving obstacle's approach is in the first rows (``h`` lowered by its approach speed
    ``−nᵀṗ``); the braking-path rows read it where it is, so they equal those of the same
    obstacle standing still (a braked arm is no escape from an obstacle that keeps coming:
    moved on along the braking path it would ask for what no command gives)."""
    robot, geom = _arm()
    centre = robot.pose(Q0)[:3, 3] + np.array([0.25, 0.0, 0.0])
    out = []
    for velocity in (None, np.array([-0.3, 0.0, 0.0])):
        ball = Obstacle(Sphere(0.06), translation(*centre), velocity, name="ball")
        lim = CollisionLimit(geom, [ball], d_influence=10.0, self_collision=False)
        v = np.full(robot.n, 0.8)
        out.append((lim.compute(robot, Q0, DT), lim.compute_with_velocity(robot, Q0, v, DT)))
    (base_s, all_s), (base_c, all_c) = out
    p = base_s.G.shape[0]
    np.testing.assert_array_equal(base_c.G, base_s.G)
    assert np.all(base_c.h < base_s.h)  # the ball comes at every link: less approach allowed
    assert all_c.G.shape[0] > p
    np.testing.assert_array_equal(all_c.G[p:], all_s.G[p:])
    np.testing.assert_array_equal(all_c.h[p:], all_s.h[p:])
