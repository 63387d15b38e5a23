"""Collision geometry: link frames and point Jacobians against pinocchio, URDF collision
reading, the bounding capsule of a mesh, and the errors of bad geometry."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import panda_urdf

from qpik.collision.geometry import RobotGeometry
from qpik.collision.mesh import bounding_capsule
from qpik.collision.obstacles import Obstacle
from qpik.collision.shapes import Box, Capsule, GeometryError, Sphere, make_shape
from qpik.collision.urdf import urdf_geometry
from qpik.collision.urdf_links import urdf_links
from qpik.robots import from_urdf, panda

pin = pytest.importorskip("pinocchio")


def _pin_panda():
    model = pin.buildModelFromUrdf(str(panda_urdf()))
    return model, model.createData()


def test_link_poses_and_point_jacobian_match_pinocchio() -> None:
    robot = from_urdf(panda_urdf(), "panda_hand", a_max=10.0)
    model, data = _pin_panda()
    links = urdf_links(robot)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(robot.limits.q_min, robot.limits.q_max)
        qp = np.concatenate([q, np.zeros(model.nq - 7)])
        pin.forwardKinematics(model, data, qp)
        pin.updateFramePlacements(model, data)
        pin.computeJointJacobians(model, data, qp)
        frames = robot.body_frames(q)
        for name in ("panda_link1", "panda_link4", "panda_link7", "panda_hand"):
            body, offset = links[name]
            fid = model.getFrameId(name)
            ours = frames.poses[body] @ offset
            np.testing.assert_allclose(ours, data.oMf[fid].homogeneous, atol=1e-12)
            local = rng.uniform(-0.1, 0.1, 3)  # a point fixed on the link
            p = ours[:3, :3] @ local + ours[:3, 3]
            jid = model.frames[fid].parentJoint
            jac6 = pin.getJointJacobian(model, data, jid, pin.LOCAL_WORLD_ALIGNED)[:, :7]
            arm = p - data.oMi[jid].translation  # shift the joint origin's rows to p
            ref = jac6[:3] - np.cross(arm, jac6[3:].T).T
            np.testing.assert_allclose(robot.point_jacobian(q, body, p), ref, atol=1e-12)


def test_dh_point_jacobian_central_difference() -> None:
    robot = panda()
    rng = np.random.default_rng(4)
    q = rng.uniform(-1, 1, 7)
    for body in range(8):
        local = np.array([0.03, -0.02, 0.05, 1.0])
        p = robot.link_poses(q)[body] @ local
        jac = robot.point_jacobian(q, body, p[:3])
        fd = np.empty((3, 7))
        for j in range(7):
            e = np.zeros(7)
            e[j] = 1e-6
            hi = robot.link_poses(q + e)[body] @ local
            lo = robot.link_poses(q - e)[body] @ local
            fd[:, j] = (hi - lo)[:3] / 2e-6
        np.testing.assert_allclose(jac, fd, atol=1e-8)
    np.testing.assert_allclose(robot.link_poses(q)[7] @ robot.tool, robot.pose(q), atol=1e-14)


def test_urdf_collisions_read_as_given_and_meshes_as_capsules() -> None:
    robot = from_urdf(panda_urdf(), "panda_hand", a_max=10.0)
    geom = urdf_geometry(robot)
    kinds = {c.link: type(c.shape).__name__ for c in geom.colliders}
    # link0..7 and the hand are meshes (capsules here); the fingers' boxes are given as boxes
    assert all(kinds[f"panda_link{i}"] == "Capsule" for i in range(8))
    assert kinds["panda_leftfinger"] == "Box"
    assert len(urdf_geometry(robot, mesh="skip").colliders) == 8  # only the finger boxes


def test_bounding_capsule_holds_every_vertex() -> None:
    rng = np.random.default_rng(5)
    pts = rng.normal(size=(500, 3)) * [0.3, 0.05, 0.08] + [0.1, 0.2, -0.1]
    cap, pose = bounding_capsule(pts)
    local = (pts - pose[:3, 3]) @ pose[:3, :3]
    t = np.clip(local[:, 2], -cap.half_length, cap.half_length)
    dist = np.linalg.norm(local - np.column_stack([0 * t, 0 * t, t]), axis=1)
    assert dist.max() <= cap.radius + 1e-12
    assert dist.max() >= cap.radius - 1e-12  # tight: the radius is reached


@pytest.mark.parametrize(
    ("make", "words"),
    [
        (lambda: Sphere(-0.1), ["Sphere", "radius", "-0.1", "> 0"]),
        (lambda: Capsule(float("nan"), 0.2), ["Capsule", "radius", "nan"]),
        (lambda: Box((0.1, 0.2)), ["Box", "size"]),
        (lambda: make_shape("cone", radius=1.0), ["cone", "sphere", "capsule"]),
    ],
)
def test_bad_shapes_name_the_field(make, words) -> None:
    with pytest.raises(GeometryError) as err:
        make()
    for w in words:
        assert w in str(err.value)


def test_missing_link_and_bad_pose_are_named() -> None:
    robot = panda()
    with pytest.raises(GeometryError, match="'link9' is not a link"):
        RobotGeometry.from_links(robot, {9: Sphere(0.1)})
    with pytest.raises(GeometryError, match="link 'link3' shape 0: pose"):
        RobotGeometry.from_links(robot, {3: (Sphere(0.1), np.full((4, 4), np.nan))})
    with pytest.raises(GeometryError, match="unknown shape"):
        RobotGeometry.from_links(robot, {3: "sphere"})


_URDF = """<robot name="two">
  <link name="base"/>
  <link name="l1"><collision><geometry>{geometry}</geometry></collision></link>
  <link name="l2"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-2" upper="2" velocity="1" effort="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" velocity="1" effort="1"/>
  </joint>
</robot>"""


@pytest.mark.parametrize(
    ("geometry", "words"),
    [
        ('<sphere radius="-0.05"/>', ["link 'l1'", "radius=-0.05", "valid: finite, > 0"]),
        ('<cylinder radius="nan" length="0.2"/>', ["link 'l1'", "radius=nan", "valid: finite"]),
        ('<box size="0.1 0 0.1"/>', ["link 'l1'", "size[1]=0.0", "valid: finite, > 0"]),
    ],
)
def test_bad_urdf_collisions_name_the_link_and_what_is_valid(tmp_path, geometry, words) -> None:
    path = tmp_path / "two.urdf"
    path.write_text(_URDF.format(geometry=geometry))
    robot = from_urdf(path, "l2", a_max=5.0)
    with pytest.raises(GeometryError) as err:
        urdf_geometry(robot)
    message = str(err.value)
    assert "\n" not in message
    for w in words:
        assert w in message, message


def test_a_pair_naming_a_missing_link_lists_the_valid_names() -> None:
    from qpik.limits import CollisionLimit

    robot = panda()
    geom = RobotGeometry.from_links(robot, {3: Sphere(0.1), 6: Sphere(0.1)})
    ball = Obstacle(Sphere(0.1), name="ball")
    with pytest.raises(GeometryError) as err:
        CollisionLimit(geom, [ball], pairs=[("link4", "ball")])  # link4 has no shape
    assert "'link4'" in str(err.value) and "['ball', 'link3', 'link6']" in str(err.value)
    with pytest.raises(GeometryError, match=r"obstacle 'o': unknown shape str; valid: Sphere"):
        Obstacle("sphere", name="o")
