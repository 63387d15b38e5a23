"""Signed distances and witness points against coal, and the collision rows' Jacobians against
finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from qpik.collision.distance import distance
from qpik.collision.geometry import RobotGeometry
from qpik.collision.obstacles import Obstacle
from qpik.collision.shapes import Box, Capsule, Cylinder, Plane, Sphere, translation
from qpik.limits import CollisionLimit
from qpik.robots import example_arm7, panda

coal = pytest.importorskip("coal")

SHAPES = {
    "sphere": Sphere(0.1),
    "capsule": Capsule(0.08, 0.3),
    "box": Box((0.2, 0.1, 0.3)),
    "cylinder": Cylinder(0.1, 0.2),
    "plane": Plane(),
}
CLOSED = {"sphere", "capsule", "plane"}  # with box-sphere: the closed forms (module doc)


def _pose(rng: np.random.Generator) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    t[:3, 3] = rng.uniform(-0.4, 0.4, 3)
    return t


def _coal(shape, pose):
    if isinstance(shape, Sphere):
        g = coal.Sphere(shape.radius)
    elif isinstance(shape, Capsule):
        g = coal.Capsule(shape.radius, shape.length)
    elif isinstance(shape, Cylinder):
        g = coal.Cylinder(shape.radius, shape.length)
    elif isinstance(shape, Box):
        g = coal.Box(*shape.size)
    else:
        g = coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0)
    return g, coal.Transform3s(pose[:3, :3].copy(), pose[:3, 3].copy())


def _closed(a: str, b: str) -> bool:
    return (a in CLOSED and b in CLOSED) or {a, b} == {"box", "sphere"} or "plane" in (a, b)


# the pairs with closed forms; the others are coal's own answers (nothing to compare)
PAIRS = [(a, b) for a in SHAPES for b in SHAPES if _closed(a, b) and not a == b == "plane"]


@pytest.mark.parametrize(("a", "b"), PAIRS)
def test_distance_matches_coal(a: str, b: str) -> None:
    rng = np.random.default_rng(hash((a, b)) % 2**32)
    sa, sb = SHAPES[a], SHAPES[b]
    for _ in range(300):  # separated and overlapping poses
        ta, tb = _pose(rng), _pose(rng)
        ours = distance(sa, ta, sb, tb)
        req, res = coal.DistanceRequest(), coal.DistanceResult()
        ga, pa = _coal(sa, ta)
        gb, pb = _coal(sb, tb)
        ref = coal.distance(ga, pa, gb, pb, req, res)
        assert abs(ours.d - ref) <= 1e-9
        np.testing.assert_allclose(ours.pb - ours.pa, ours.d * ours.n, atol=1e-12)
        if ref > 1e-6:  # separated: unique witness points and normal
            np.testing.assert_allclose(ours.pa, res.getNearestPoint1(), atol=1e-9)
            np.testing.assert_allclose(ours.pb, res.getNearestPoint2(), atol=1e-9)
            np.testing.assert_allclose(ours.n, res.normal, atol=1e-9)


def _scene(robot, rng):
    geom = RobotGeometry.from_links(
        robot,
        {
            2: Capsule(0.05, 0.2),
            4: (Box((0.08, 0.06, 0.2)), translation(0.0, 0.0, 0.05)),
            5: Cylinder(0.04, 0.1),
            7: Sphere(0.06),
        },
    )
    obstacles = [
        Obstacle(Sphere(0.1), translation(0.4, 0.1, 0.5), [0.1, -0.05, 0.02], name="ball"),
        Obstacle(Capsule(0.05, 0.4), _pose(rng), [0.0, 0.1, 0.0, 0.3, 0.0, 0.1], name="bar"),
        Obstacle(Plane(), translation(0.0, 0.0, -0.2), name="floor"),
    ]
    return geom, obstacles


@pytest.mark.parametrize("make", [panda, example_arm7])
def test_row_is_the_distance_rate(make) -> None:
    """``−G v`` is ``ḋ`` of every pair, robot and obstacle moving (central differences)."""
    robot = make()
    rng = np.random.default_rng(7)
    geom, obstacles = _scene(robot, rng)
    lim = CollisionLimit(geom, obstacles, d_influence=10.0, self_collision=False)
    lim.self_pairs = [(0, 2), (0, 3), (1, 3)]
    dt, h = 1e-3, 1e-6
    checked = 0
    for _ in range(6):
        q = rng.uniform(-1.5, 1.5, robot.n)
        v = rng.normal(size=robot.n)
        rows = lim.compute(robot, q, dt)
        states = lim.pair_states(q)
        assert rows.G.shape[0] == len(states)
        for ob in obstacles:  # move the obstacles along their twists by ±h
            ob.base = ob.pose.copy()

        def at(sign: float, q: np.ndarray = q, v: np.ndarray = v) -> np.ndarray:
            for ob in obstacles:
                t = ob.base.copy()
                t[:3, :3] = Rotation.from_rotvec(sign * h * ob.twist[3:]).as_matrix() @ t[:3, :3]
                t[:3, 3] += sign * h * ob.twist[:3]
                ob.pose = t
            d = np.array([s.contact.d for s in lim.pair_states(q + sign * h * v)])
            for ob in obstacles:
                ob.pose = ob.base
            return d

        rate = (at(1.0) - at(-1.0)) / (2 * h)
        # row i: -g v <= bound(d) + n·ṗ_obs  <=>  ḋ = g v + n·ṗ_obs
        a_eff = np.minimum(lim.a_brake, 0.5 * np.abs(rows.G) @ robot.limits.a_max)
        bounds = [
            lim.approach_bound(s.contact.d, dt, a) for s, a in zip(states, a_eff, strict=True)
        ]
        extra = rows.h - np.array(bounds)
        err = np.abs(-(rows.G @ v) + extra - rate)
        assert np.all(err <= 1e-6 * (1 + np.abs(rate))), (err, rate)
        checked += len(states)
    assert checked >= 6 * 10


@pytest.mark.parametrize("make", [panda, example_arm7])
def test_kernel_rows_match_numpy(make) -> None:
    """The compiled kernel, its plain Python run and the numpy path give the same rows."""
    robot = make()
    rng = np.random.default_rng(11)
    geom = RobotGeometry.from_links(
        robot,
        {
            2: Capsule(0.05, 0.2),
            4: Sphere(0.07),
            6: (Capsule(0.04, 0.1), _pose(rng)),
            7: Sphere(0.06),
        },
    )
    obstacles = [
        Obstacle(Sphere(0.1), translation(0.4, 0.1, 0.5), [0.1, -0.05, 0.02, 0.0, 0.3, 0.0]),
        Obstacle(Capsule(0.05, 0.4), _pose(rng), [0.0, 0.1, 0.0, 0.3, 0.0, 0.1], name="bar"),
        Obstacle(Box((0.3, 0.2, 0.1)), _pose(rng), name="crate"),
        Obstacle(Plane(), translation(0.0, 0.0, -0.2), name="floor"),
    ]
    runs = {}
    for mode in (None, False, True):
        lim = CollisionLimit(geom, obstacles, d_influence=10.0, self_collision=False, compiled=mode)
        lim.self_pairs = [(0, 2), (0, 3), (1, 3)]
        lim.obstacle_pairs = [
            (i, k) for i in range(4) for k in range(4) if not (k == 2 and i in (0, 2))
        ]  # the box only with spheres: the kernel's pairs
        runs[mode] = [lim.compute(robot, rng.uniform(-1.5, 1.5, robot.n), 1e-3) for _ in range(5)]
        rng = np.random.default_rng(11)  # the same q for every mode
        _pose(rng), _pose(rng), _pose(rng)
    for mode in (False, True):
        for a, b in zip(runs[None], runs[mode], strict=True):
            assert (
                a.G.shape == b.G.shape == (len(lim.self_pairs) + len(lim.obstacle_pairs), robot.n)
            )
            np.testing.assert_allclose(b.G, a.G, atol=1e-12)
            np.testing.assert_allclose(b.h, a.h, atol=1e-9)


def _tree_frames(q: np.ndarray, fixed: np.ndarray, axis: np.ndarray, prismatic: np.ndarray):
    """The bodies of ``M_0 X_1 M_1 ⋯`` in numpy, each joint's motion from scipy's rotation."""
    from types import SimpleNamespace

    from scipy.spatial.transform import Rotation

    n = q.shape[0]
    poses, axes, points = np.empty((n + 1, 4, 4)), np.empty((n, 3)), np.empty((n, 3))
    poses[0] = np.eye(4)
    for i in range(n):
        joint = poses[i] @ fixed[i]
        axes[i], points[i] = joint[:3, :3] @ axis[i], joint[:3, 3]
        x = np.eye(4)
        if prismatic[i]:
            x[:3, 3] = q[i] * axis[i]
        else:
            x[:3, :3] = Rotation.from_rotvec(q[i] * axis[i]).as_matrix()
        poses[i + 1] = joint @ x
    return SimpleNamespace(poses=poses, axes=axes, points=points)


def test_tree_frames_kernel_matches_numpy() -> None:
    robot = example_arm7()
    q = np.random.default_rng(2).uniform(-2, 2, robot.n)
    ref = _tree_frames(q, robot.fixed, robot.axis, robot.prismatic)
    for compiled in (True, False):
        got = robot.with_kernels(compiled).body_frames(q)
        np.testing.assert_allclose(got.poses, ref.poses, atol=1e-14)
        np.testing.assert_allclose(got.axes, ref.axes, atol=1e-14)
        np.testing.assert_allclose(got.points, ref.points, atol=1e-14)
