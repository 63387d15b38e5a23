"""Collision geometry read from MJCF geoms: distances against MuJoCo's own ``mj_geomDistance``
on random configurations, the rows' Jacobians against finite differences of MuJoCo's geom
poses, and the errors of geoms without a collision shape."""

from __future__ import annotations

import numpy as np
import pytest

from qpik.collision.distance import distance
from qpik.collision.mjcf import mjcf_geometry, mjcf_links
from qpik.collision.shapes import GeometryError
from qpik.limits import CollisionLimit

mujoco = pytest.importorskip("mujoco")
pytest.importorskip("coal")  # box-capsule, cylinder pairs

SEPARATED_TOL = 1e-9  # [m]: apart, both are exact to the solvers' 1e-12 tolerances
SHALLOW_TOL = 1e-6  # [m]: overlapping by < SHALLOW, both depths come from iterative solvers
SHALLOW = 0.05  # [m]; deeper, coal's and MuJoCo's EPA depths differ (only the sign is checked)

ARM = """
<mujoco model="geoms">
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    <geom name="post" type="capsule" fromto="0.45 -0.3 0 0.45 -0.3 0.8" size="0.05"/>
    <geom name="crate" type="box" pos="-0.4 0.3 0.3" size="0.1 0.15 0.08" euler="0.3 0 0.5"/>
    <geom name="ball" type="sphere" pos="0.2 0.45 0.6" size="0.09"/>
    <body name="base" pos="0 0 0.1">
      <geom name="base_cyl" type="cylinder" size="0.08 0.05"/>
      <body name="upper" pos="0 0 0.1">
        <joint name="j1" type="hinge" axis="0 0 1"/>
        <geom name="shoulder" type="sphere" size="0.07"/>
        <body name="arm" pos="0 0 0.05">
          <joint name="j2" type="hinge" axis="0 1 0"/>
          <geom name="arm_cap" type="capsule" fromto="0 0 0 0.35 0 0.2" size="0.045"/>
          <body name="fore" pos="0.35 0 0.2" euler="0 0.4 0">
            <joint name="j3" type="hinge" axis="0 1 0"/>
            <geom name="fore_box" type="box" pos="0.15 0 0" size="0.14 0.04 0.03"/>
            <body name="wrist" pos="0.3 0 0">
              <joint name="j4" type="hinge" axis="1 0 0"/>
              <geom name="wrist_cyl" type="cylinder" pos="0.05 0 0" size="0.04 0.05"
                    euler="0 1.5708 0"/>
              <geom name="visual_only" type="sphere" size="0.2" contype="0" conaffinity="0"/>
              <site name="ee" pos="0.12 0 0"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def _robot(xml: str = ARM):
    from qpik.robots.mujoco import MujocoRobot

    return MujocoRobot.from_xml(xml, limits={"v_max": 2.0, "a_max": 10.0})


def _geom_pose(data, g: int) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = data.geom_xmat[g].reshape(3, 3), data.geom_xpos[g]
    return t


def test_links_and_colliders_follow_the_model() -> None:
    robot = _robot()
    links = mjcf_links(robot)
    assert {k: v[0] for k, v in links.items()} == {
        "base": 0, "upper": 1, "arm": 2, "fore": 3, "wrist": 4,
    }  # fmt: skip
    geom = mjcf_geometry(robot)
    names = [c.link for c in geom.colliders]
    assert names == ["base", "upper", "arm", "fore", "wrist"]  # no visual-only geom, no world
    kinds = [type(c.shape).__name__ for c in geom.colliders]
    assert kinds == ["Cylinder", "Sphere", "Capsule", "Box", "Cylinder"]
    cap = geom.colliders[2].shape
    assert cap.radius == pytest.approx(0.045)
    assert cap.length == pytest.approx(np.hypot(0.35, 0.2))  # fromto: the segment's length
    assert len(mjcf_geometry(robot, collide_only=False)) == 6


def test_distances_match_mj_geom_distance_on_random_configurations() -> None:
    """Every robot–robot pair on non-adjacent bodies and every robot–world-geom pair, at 30
    random ``q``: our signed distance (closed forms and coal) against ``mj_geomDistance``:
    to 1e-9 m apart, 1e-6 m overlapping by less than 5 cm, the sign deeper."""
    robot = _robot()
    model, data = robot.model, mujoco.MjData(robot.model)
    geom = mjcf_geometry(robot)
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in
           ("base_cyl", "shoulder", "arm_cap", "fore_box", "wrist_cyl")]  # fmt: skip
    world = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in
             ("post", "crate", "ball")]  # fmt: skip
    pairs = [(i, j) for i in range(5) for j in range(i + 1, 5) if j - i > 1]
    rng = np.random.default_rng(4)
    checked, near = 0, 0
    for _ in range(30):
        q = rng.uniform(-2.5, 2.5, robot.n)
        poses = geom.place(q).poses
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        for i in range(5):  # our placement is MuJoCo's
            np.testing.assert_allclose(poses[i], _geom_pose(data, ids[i]), atol=1e-12)
        cases = [(geom.colliders[i].shape, poses[i], ids[i], geom.colliders[j].shape, poses[j],
                  ids[j]) for i, j in pairs]  # fmt: skip
        from qpik.collision.mjcf import _shape

        for g in world:
            shape, _ = _shape(mujoco, model, g, "w", "error", "error")
            cases += [(geom.colliders[i].shape, poses[i], ids[i], shape, _geom_pose(data, g), g)
                      for i in range(1, 5)]  # fmt: skip
        for sa, ta, ga, sb, tb, gb in cases:
            ref = mujoco.mj_geomDistance(model, data, ga, gb, 10.0, None)
            d = distance(sa, ta, sb, tb).d
            label = (model.geom(ga).name, model.geom(gb).name, d, ref)
            if ref >= 0.0:
                assert abs(d - ref) <= SEPARATED_TOL, label
            elif ref > -SHALLOW:
                assert abs(d - ref) <= SHALLOW_TOL, label
            else:
                assert d < 0.0, label
            checked += 1
            near += -SHALLOW < ref < 0.05
    assert checked == 30 * (len(pairs) + 4 * len(world))
    assert near >= 10  # close and overlapping pairs were among them


def test_rows_on_a_mujoco_robot_are_the_distance_rate() -> None:
    """``-G v`` is the rate of the distance MuJoCo measures, by central differences."""
    robot = _robot()
    model, data = robot.model, mujoco.MjData(robot.model)
    from qpik.collision.obstacles import Obstacle
    from qpik.collision.shapes import Sphere, translation

    ball = Obstacle(Sphere(0.09), translation(0.2, 0.45, 0.6), name="ball")
    lim = CollisionLimit(mjcf_geometry(robot), [ball], d_influence=10.0, self_collision=False)
    lim.obstacle_pairs = [(3, 0)]  # fore_box – ball: coal; wrist is on a later body
    g_box = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "fore_box")
    g_ball = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "ball")
    rng = np.random.default_rng(9)
    for _ in range(5):
        q, v = rng.uniform(-1.5, 1.5, robot.n), rng.uniform(-1.0, 1.0, robot.n)
        rows = lim.compute(robot, q, 1e-3)

        def d_of(x):
            data.qpos[:] = x
            mujoco.mj_kinematics(model, data)
            return mujoco.mj_geomDistance(model, data, g_box, g_ball, 10.0, None)

        eps = 1e-6
        rate = (d_of(q + eps * v) - d_of(q - eps * v)) / (2 * eps)
        assert -(rows.G[0] @ v) == pytest.approx(rate, abs=1e-4)


ELLIPSOID = ARM.replace('type="sphere" size="0.07"', 'type="ellipsoid" size="0.07 0.05 0.04"')
PLANE_ON_ARM = ARM.replace(
    '<geom name="base_cyl"', '<geom name="deck" type="plane" size="1 1 1"/><geom name="base_cyl"'
)


def test_geoms_without_a_shape_name_the_geom_and_what_is_valid() -> None:
    geom = mjcf_geometry(_robot(ELLIPSOID))
    assert geom.colliders[1].shape.radius == pytest.approx(0.07)  # the bounding sphere
    with pytest.raises(GeometryError, match=r"shoulder.*'upper'.*ellipsoid.*valid: sphere"):
        mjcf_geometry(_robot(ELLIPSOID), ellipsoid="error")
    with pytest.raises(GeometryError, match=r"deck.*'base'.*plane geom.*valid: sphere"):
        mjcf_geometry(_robot(PLANE_ON_ARM))
    with pytest.raises(GeometryError, match=r"mesh='cone' is invalid; valid: \['capsule'"):
        mjcf_geometry(_robot(), mesh="cone")


def test_a_penetration_coal_does_not_resolve_gives_the_bounding_spheres() -> None:
    """Base cylinder and arm capsule overlapping deeply (a configuration of the model above):
    coal's EPA returns −DBL_MAX there; the distance is the bounding spheres', finite and below
    MuJoCo's −0.0593 m (the spheres hold the shapes, so it never over-estimates)."""
    from qpik.collision.shapes import Capsule, Cylinder, translation

    pose = np.array(
        [[-0.19529824317100125, 0.972959674272775, 0.12332099761734058, -0.02485614171420777],
         [-0.822674646909287, -0.2309750467886427, 0.5194775770845788, -0.10470405302293753],
         [0.5339148073869094, 0.0, 0.8455382773434917, 0.07957631180011063],
         [0.0, 0.0, 0.0, 1.0]]
    )  # fmt: skip
    c = distance(Cylinder(0.08, 0.1), translation(0.0, 0.0, 0.1), Capsule(0.045, 0.4031), pose)
    assert np.isfinite(c.d) and c.d < -0.0593
    assert np.all(np.isfinite(c.n)) and abs(np.linalg.norm(c.n) - 1.0) < 1e-12
