"""``link_frames(q)``: the frames a drawing of the arm joins, against independent references.

References: the closed form of a planar two-link arm (both DH conventions), pinocchio's joint
placements of the URDF arm, MuJoCo's joint anchors of the exported DH arm, and each robot's
own world Jacobian (whose angular columns are the joint axes the frames must carry).
"""

from __future__ import annotations

from importlib import resources

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import qpik
from qpik.errors import InvalidInputError
from qpik.robots import DHChain, JointLimits


def _limits(n: int) -> JointLimits:
    return JointLimits.create(n, -np.pi, np.pi, 1.0, 10.0)


def _planar_origins(t1: float, t2: float) -> np.ndarray:
    """Base, elbow and tip of a planar arm with unit links (hand derivation)."""
    elbow = [np.cos(t1), np.sin(t1), 0.0]
    tip = [np.cos(t1) + np.cos(t1 + t2), np.sin(t1) + np.sin(t1 + t2), 0.0]
    return np.array([[0.0, 0.0, 0.0], elbow, tip])


@pytest.mark.parametrize("q", [(0.0, 0.0), (0.4, -1.1), (2.5, 0.7)])
def test_standard_dh_frames_of_a_planar_arm_are_its_closed_form(q: tuple[float, float]) -> None:
    arm = DHChain([(0.0, 1.0, 0.0), (0.0, 1.0, 0.0)], _limits(2))
    frames = arm.link_frames(np.array(q))
    assert frames.shape == (4, 4, 4)
    base, elbow, tip = _planar_origins(*q)
    np.testing.assert_allclose(frames[:, :3, 3], [base, elbow, tip, tip], atol=1e-12)
    np.testing.assert_allclose(frames[-1], arm.pose(np.array(q)), atol=1e-12)


@pytest.mark.parametrize("q", [(0.0, 0.0), (0.4, -1.1), (2.5, 0.7)])
def test_modified_dh_frames_of_a_planar_arm_are_its_closed_form(q: tuple[float, float]) -> None:
    tool = np.eye(4)
    tool[0, 3] = 1.0  # the second link's length sits in the tool of the proximal form
    arm = DHChain([(0.0, 0.0, 0.0), (0.0, 1.0, 0.0)], _limits(2), convention="modified", tool=tool)
    frames = arm.link_frames(np.array(q))
    base, elbow, tip = _planar_origins(*q)
    np.testing.assert_allclose(frames[:, :3, 3], [base, base, elbow, tip], atol=1e-12)


def test_dh_frames_carry_the_joint_axes_of_the_jacobian() -> None:
    arm = qpik.robots.paper_arm()
    q = np.array([0.3, -0.7, 1.1, 0.2, -0.4])
    frames, jac = arm.link_frames(q), arm.pose_jacobian(q)
    # standard DH: joint i turns about the z axis of frame i - 1
    np.testing.assert_allclose(frames[: arm.n, :3, 2], jac[3:].T, atol=1e-12)


def test_urdf_joint_frames_are_pinocchios_joint_placements() -> None:
    pin = pytest.importorskip("pinocchio")
    path = str(resources.files("qpik") / "data" / "example_arm7.urdf")
    robot = qpik.robots.from_urdf(path, tip="tool", a_max=10.0)
    model = pin.buildModelFromUrdf(path)
    data = model.createData()
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = rng.uniform(-1.5, 1.5, robot.n)
        q_pin = np.zeros(model.nq)
        for name, value in zip(robot.joint_names, q, strict=True):
            q_pin[model.idx_qs[model.getJointId(name)]] = value
        pin.forwardKinematics(model, data, q_pin)
        frames = robot.link_frames(q)
        assert frames.shape == (robot.n + 2, 4, 4)
        np.testing.assert_allclose(frames[0], np.eye(4), atol=1e-12)
        for i, name in enumerate(robot.joint_names):
            # pinocchio's placement is after the joint's own rotation, ours before it
            placement = data.oMi[model.getJointId(name)]
            turn = Rotation.from_rotvec(robot.axis[i] * q[i]).as_matrix()
            np.testing.assert_allclose(frames[i + 1, :3, 3], placement.translation, atol=1e-10)
            np.testing.assert_allclose(frames[i + 1, :3, :3] @ turn, placement.rotation, atol=1e-10)
        np.testing.assert_allclose(frames[-1], robot.pose(q), atol=1e-12)
        # each joint turns about its own axis, expressed in its frame
        world_axes = np.einsum("kij,kj->ki", frames[1:-1, :3, :3], robot.axis)
        np.testing.assert_allclose(world_axes, robot.pose_jacobian(q)[3:].T, atol=1e-10)


def test_mujoco_joint_anchors_are_the_dh_frames_of_the_exported_arm() -> None:
    pytest.importorskip("mujoco")
    from qpik.robots.mujoco import MujocoRobot

    arm = qpik.robots.paper_arm()
    twin = MujocoRobot.from_chain(arm)
    q = np.array([0.5, -0.2, 0.9, 1.3, -0.6])
    dh, mj = arm.link_frames(q)[:, :3, 3], twin.link_frames(q)[:, :3, 3]
    assert mj.shape == (arm.n + 2, 3)
    # standard DH frame i lies on joint i + 1's axis, where MuJoCo anchors that joint
    np.testing.assert_allclose(mj[2 : arm.n + 1], dh[1 : arm.n], atol=1e-9)
    np.testing.assert_allclose(mj[-1], arm.position(q), atol=1e-9)


@pytest.mark.parametrize("robot", [qpik.robots.paper_arm(), qpik.robots.example_arm7()])
def test_link_frames_reject_a_wrong_q_before_computing(robot: object) -> None:
    with pytest.raises(InvalidInputError, match="q"):
        robot.link_frames(np.zeros(3))  # type: ignore[attr-defined]
    with pytest.raises(InvalidInputError, match="finite"):
        robot.link_frames(np.full(robot.n, np.nan))  # type: ignore[attr-defined]
