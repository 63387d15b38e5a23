"""The fused collision step (:mod:`qpik.compiled.collision_step`): its DH frames against the
chain's numpy frames, its rows (compiled and plain) against the placed-kernel and numpy paths
with and without the braking path of the previous command, its distances against coal, and the
obstacles it re-reads when they move."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import assert_meet_relaxed_rows
from scipy.spatial.transform import Rotation

from qpik.collision.geometry import RobotGeometry
from qpik.collision.obstacles import Obstacle
from qpik.collision.shapes import Box, Capsule, Plane, Sphere, translation
from qpik.compiled import collision_step
from qpik.compiled.chain_arrays import DHArrays
from qpik.errors import InvalidInputError
from qpik.limits import CollisionLimit
from qpik.robots import example_arm7, panda, paper_arm
from qpik.step import StepStatus

DT = 1e-3


def _pose(rng: np.random.Generator) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    t[:3, 3] = rng.uniform(-0.4, 0.4, 3)
    return t


@pytest.mark.parametrize("make", [panda, paper_arm])  # modified and standard DH
def test_dh_frames_kernel_matches_the_chain(make) -> None:
    robot = make()
    k = DHArrays.from_chain(robot)
    rng = np.random.default_rng(3)
    for run in (collision_step.compiled_run(), collision_step.plain_run()):
        for _ in range(5):
            q = rng.uniform(-2.5, 2.5, robot.n)
            ref = robot.body_frames(q)
            poses, axes, points = (
                np.empty((robot.n + 1, 4, 4)),
                np.empty((robot.n, 3)),
                np.empty((robot.n, 3)),
            )
            run.dh_frames_kernel(q, k.d, k.a, k.cos_alpha, k.sin_alpha, k.offset, k.modified,
                                 k.base, poses, axes, points)  # fmt: skip
            np.testing.assert_allclose(poses, ref.poses, atol=1e-13)
            np.testing.assert_allclose(axes, ref.axes, atol=1e-13)
            np.testing.assert_allclose(points, ref.points, atol=1e-13)


def _scene(robot, rng):
    links = (2, 4, 6, 7) if robot.n >= 7 else (2, 3, 4, 5)
    shapes = (Capsule(0.05, 0.2), Sphere(0.07), (Capsule(0.04, 0.1), _pose(rng)), Sphere(0.06))
    geom = RobotGeometry.from_links(robot, dict(zip(links, shapes, strict=True)))
    obstacles = [
        Obstacle(Sphere(0.1), translation(0.4, 0.1, 0.5), [0.1, -0.05, 0.02, 0.0, 0.3, 0.0]),
        Obstacle(Capsule(0.05, 0.4), _pose(rng), [0.0, 0.1, 0.0, 0.3, 0.0, 0.1], name="bar"),
        Obstacle(Box((0.3, 0.2, 0.1)), _pose(rng), name="crate"),
        Obstacle(Plane(), translation(0.0, 0.0, -0.2), name="floor"),
    ]
    limits = {}
    for mode in (None, False, True):
        lim = CollisionLimit(geom, obstacles, d_influence=0.3, self_collision=False, compiled=mode)
        lim.self_pairs = [(0, 2), (0, 3), (1, 3)]
        lim.obstacle_pairs = [
            (i, k) for i in range(4) for k in range(4) if not (k == 2 and i in (0, 2))
        ]  # the box only with spheres: the kernels' pairs
        limits[mode] = lim
    return limits


@pytest.mark.parametrize("make", [panda, paper_arm, example_arm7])  # DH (both) and URDF tree
def test_fused_rows_match_the_placed_and_numpy_paths(make) -> None:
    """Rows, bounds and the distance cut (``d_influence`` 0.3 m keeps some pairs out) of the
    fused step equal the numpy path's at rest, and with a previous command (the braking-path
    rows after them) the placed kernel's and the numpy path's."""
    robot = make()
    rng = np.random.default_rng(5)
    limits = _scene(robot, rng)
    placed = _scene(robot, np.random.default_rng(5))[True]
    placed._fused_off = True  # the placed kernel path (frames from the chain, then the kernel)
    counts = set()
    for _ in range(30):
        q = rng.uniform(-1.5, 1.5, robot.n)
        v = rng.uniform(-1.0, 1.0, robot.n)
        ref = limits[None].compute(robot, q, DT)
        ref_v = placed.compute_with_velocity(robot, q, v, DT)
        numpy_v = limits[None].compute_with_velocity(robot, q, v, DT)  # numpy braking path
        assert numpy_v.G.shape == ref_v.G.shape and numpy_v.G.shape[0] > ref.G.shape[0]
        np.testing.assert_allclose(numpy_v.G, ref_v.G, atol=1e-12)
        np.testing.assert_allclose(numpy_v.h, ref_v.h, atol=1e-9)
        counts.add(ref.G.shape[0])
        for mode in (False, True):
            got = limits[mode].compute(robot, q, DT)
            assert got.G.shape == ref.G.shape
            np.testing.assert_allclose(got.G, ref.G, atol=1e-12)
            np.testing.assert_allclose(got.h, ref.h, atol=1e-9)
            got_v = limits[mode].compute_with_velocity(robot, q, v, DT)
            assert got_v.G.shape == ref_v.G.shape
            np.testing.assert_allclose(got_v.G, ref_v.G, atol=1e-12)
            np.testing.assert_allclose(got_v.h, ref_v.h, atol=1e-9)
            assert limits[mode]._fused is not None  # the fused step did run
    assert len(counts) > 1  # the cut did vary


def test_fused_distances_match_coal() -> None:
    """Every pair's distance of the fused step against coal's on the chain's own frames."""
    coal = pytest.importorskip("coal")
    robot = panda()
    rng = np.random.default_rng(8)
    lim = _scene(robot, rng)[True]
    geom = lim.geometry

    def coal_of(shape, pose):
        if isinstance(shape, Sphere):
            g = coal.Sphere(shape.radius)
        elif isinstance(shape, Capsule):
            g = coal.Capsule(shape.radius, shape.length)
        elif isinstance(shape, Box):
            g = coal.Box(*shape.size)
        else:
            g = coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0)
        return g, coal.Transform3s(pose[:3, :3].copy(), pose[:3, 3].copy())

    req = coal.DistanceRequest()
    req.gjk_tolerance = req.epa_tolerance = 1e-12
    for _ in range(10):
        q = rng.uniform(-1.5, 1.5, robot.n)
        lim.compute(robot, q, DT)
        dist = lim._fused.dist
        poses = geom.place(q).poses
        pairs = [(geom.colliders[i].shape, poses[i], geom.colliders[j].shape, poses[j])
                 for i, j in lim.self_pairs]  # fmt: skip
        pairs += [(geom.colliders[i].shape, poses[i], lim.obstacles[k].shape,
                   lim.obstacles[k].pose) for i, k in lim.obstacle_pairs]  # fmt: skip
        for m, (sa, ta, sb, tb) in enumerate(pairs):
            ga, fa = coal_of(sa, ta)
            gb, fb = coal_of(sb, tb)
            ref = coal.distance(ga, fa, gb, fb, req, coal.DistanceResult())
            assert abs(dist[m] - ref) <= 1e-9, (m, dist[m], ref)


def test_moved_obstacles_are_re_read_and_bad_states_raise() -> None:
    robot = panda()
    geom = RobotGeometry.from_links(robot, {7: Sphere(0.05)})
    ball = Obstacle(Sphere(0.05), translation(0.5, 0.0, 0.5), name="ball")
    lim = CollisionLimit(geom, [ball], d_influence=10.0, self_collision=False)
    q = np.zeros(robot.n)
    tip = geom.place(q).poses[0][:3, 3]
    d0 = np.linalg.norm(tip - [0.5, 0.0, 0.5]) - 0.1
    h0 = lim.compute(robot, q, DT).h[0]
    assert abs(lim._fused.dist[0] - d0) < 1e-12
    with pytest.raises(ValueError):
        ball.pose[0, 3] = 0.0  # read-only: moved only through move()
    ball.move(translation(tip[0] + 0.3, tip[1], tip[2]), [-0.2, 0.0, 0.0])
    h1 = lim.compute(robot, q, DT).h[0]
    assert abs(lim._fused.dist[0] - 0.2) < 1e-12  # the new pose was read
    assert h1 != h0
    bad = q.copy()
    bad[2] = np.nan
    with pytest.raises(InvalidInputError):
        lim.compute(robot, bad, DT)


def _u_form_pair(monkeypatch):
    """The example arm, its capsules, a strict controller compiled and one on the general
    path."""
    from qpik import ControllerConfig, QPController, hotpath

    robot = example_arm7()
    cfg = ControllerConfig(dt=DT, priority="strict")
    fast = QPController(robot, cfg)
    monkeypatch.setattr(hotpath, "ENABLED", False)
    slow = QPController(robot, cfg)
    monkeypatch.undo()
    assert fast._hot is not None and slow._hot is None
    return robot, RobotGeometry.capsule_chain(robot, 0.05), fast, slow


Q7 = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0])


def test_u_form_with_collision_rows_runs_compiled_and_matches_the_general_path(
    monkeypatch,
) -> None:
    """``step(q, v, u, z, limits=[CollisionLimit])`` takes the compiled step with the kernel's
    rows: the same command as the general path (which relaxes), the margin held at 1 kHz."""
    from qpik.tasks.pose import pose_error

    robot, geom, fast, slow = _u_form_pair(monkeypatch)
    ball = Obstacle(Sphere(0.08), translation(0.45, 0.0, 0.55), name="ball")
    lim = CollisionLimit(geom, [ball], self_collision=False)
    target = robot.pose(Q7).copy()
    target[:3, 3] = [0.45, 0.0, 0.55]  # inside the ball
    q, v, worst = Q7.copy(), np.zeros(robot.n), np.inf
    kinds = set()
    for _ in range(1500):
        u, z = 5.0 * pose_error(target, robot.pose(q)), Q7 - q
        a, b = fast.step(q, v, u, z, limits=[lim]), slow.step(q, v, u, z, limits=[lim])
        np.testing.assert_allclose(a.v, b.v, atol=1e-9)
        kinds.add(type(a).__name__)
        v = a.v
        q = q + v * DT
        worst = min(worst, lim.min_distance(q))
    assert kinds == {"HotStepResult"}  # every step compiled
    assert worst >= lim.d_min - 1e-4
    assert lim.min_distance(q) <= lim.d_min + 5e-3  # it did press against the margin


def test_u_form_rows_the_box_cannot_meet_are_relaxed_in_the_compiled_step(monkeypatch) -> None:
    """Inside the margin with an obstacle closing at 3 m/s the rows are infeasible in the box:
    the compiled step relaxes them as the general path does (status RELAXED, the same
    relaxation and message) and answers the step itself."""
    from qpik.engine.results import HotStepResult

    robot, geom, fast, slow = _u_form_pair(monkeypatch)
    tip = robot.position(Q7)
    ball = Obstacle(Sphere(0.08), translation(tip[0] + 0.1, tip[1], tip[2]), [-3.0, 0.0, 0.0])
    lim = CollisionLimit(geom, [ball], self_collision=False)
    assert lim.min_distance(Q7) < 0.0
    zero = np.zeros(robot.n)
    a = fast.step(Q7, zero, np.zeros(6), zero, limits=[lim])
    b = slow.step(Q7, zero, np.zeros(6), zero, limits=[lim])
    assert isinstance(a, HotStepResult) and not isinstance(b, HotStepResult)
    assert a.status == b.status == StepStatus.RELAXED
    assert a.message == b.message and "relaxed by up to" in a.message
    assert a.relaxation == pytest.approx(b.relaxation, rel=1e-9) and a.relaxation > 0.0
    assert a.box.contains(a.v, 1e-9)
    np.testing.assert_allclose(a.v, b.v, atol=1e-9)


@pytest.mark.parametrize("priority", ["strict", "weighted"])
def test_u_form_relaxed_and_fallback_steps_are_the_general_paths(priority: str) -> None:
    """A ball falling onto the tool at 1 m/s, faster than the box lets the arm give way, in
    the ``u`` form: the compiled step relaxes the rows (RELAXED) and, where daqp calls the
    relaxed QP empty all the same, gives the general path's fallback, the relaxed rows' point
    (FALLBACK). Every field a user reads is the general path's (but on the few steps where one
    path's daqp solves the relaxed QP and the other's calls it empty: both answers then meet
    the relaxed rows), and every command is finite and inside its box."""
    from qpik import ControllerConfig, QPController
    from qpik.engine.results import HotStepResult
    from qpik.tasks.pose import pose_error
    from qpik.testing import general_path

    arm = example_arm7()
    q, v = np.array([0.8, 0.7, 0.0, -1.2, 0.0, 0.9, 0.0]), np.zeros(7)
    start = arm.position(q) + np.array([0.0, 0.0, 0.12])
    ball = Obstacle(Sphere(0.03), translation(*start))
    lim = CollisionLimit(RobotGeometry.capsule_chain(arm, 0.05), [ball], self_collision=False)
    cfg = ControllerConfig(dt=DT, priority=priority)
    fast = QPController(arm, cfg)
    with general_path():
        slow = QPController(arm, cfg)
    target, q0 = arm.pose(q), q.copy()
    seen = {StepStatus.RELAXED: 0, StepStatus.FALLBACK: 0}
    diverged = 0
    for k in range(300):
        ball.move(translation(*(start - np.array([0.0, 0.0, 1.0 * k * DT]))), dt=DT)
        u, z = 4.0 * pose_error(target, arm.pose(q)), q0 - q
        a, b = fast.step(q, v, u, z, limits=[lim]), slow.step(q, v, u, z, limits=[lim])
        assert isinstance(a, HotStepResult)
        assert a.box.contains(a.v) and np.all(np.isfinite(a.v))
        if StepStatus.FALLBACK in (a.status, b.status) and a.status is not b.status:
            # the same relaxed QP solved by one daqp workspace, called empty by the other
            assert_meet_relaxed_rows(lim.compute_with_velocity(arm, q, v, DT), [a, b])
            diverged += 1
            v = a.v
            q = q + v * DT
            continue
        np.testing.assert_allclose(a.v, b.v, rtol=0, atol=1e-9)
        assert a.status is b.status, (k, a.status, b.status, b.message)
        assert a.message == b.message
        assert a.relaxation == pytest.approx(b.relaxation, rel=1e-9, abs=1e-12)
        assert (a.scale, a.levels_solved, a.unreachable) == (
            b.scale,
            b.levels_solved,
            b.unreachable,
        )
        np.testing.assert_array_equal(a.active, b.active)
        np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-13)
        if a.status in seen:
            seen[a.status] += 1
            assert a.relaxation > 0.0 and "relaxed by up to" in a.message
        v = a.v
        q = q + v * DT
    assert seen[StepStatus.RELAXED] > 20, seen
    assert diverged <= 3, diverged  # the two paths agree on every other step
