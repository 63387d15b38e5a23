"""The Robot protocol: who implements it, what pose/pose_jacobian mean, use by the controller."""

from __future__ import annotations

from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
from conftest import central_difference
from scipy.spatial.transform import Rotation

from qpik import ControllerConfig, QPController, dls_step
from qpik.robots import (
    JointLimits,
    Robot,
    TreeChain,
    example_arm7,
    from_urdf,
    panda,
    paper_arm,
)

mujoco = pytest.importorskip("mujoco")
from qpik.robots.mujoco import MujocoRobot  # noqa: E402


def _panda_urdf() -> Path:
    files = metadata.files("example-robot-data") or []
    found = [f for f in files if str(f).endswith("panda_description/urdf/panda.urdf")]
    assert found, "example-robot-data ships panda_description/urdf/panda.urdf"
    return Path(str(found[0].locate()))


def _prismatic_chain() -> TreeChain:
    """A hand-built 4-joint chain (revolute, prismatic, revolute, revolute), rotated fixed
    transforms between them."""
    rng = np.random.default_rng(30)
    fixed = np.tile(np.eye(4), (5, 1, 1))
    for m in fixed:
        m[:3, :3] = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
        m[:3, 3] = rng.uniform(-0.2, 0.2, size=3)
    axis = rng.normal(size=(4, 3))
    limits = JointLimits.create(4, -2.0, 2.0, 1.0, 10.0)  # [rad or m], [/s], [/s²]
    return TreeChain(fixed, axis, [False, True, False, False], limits, name="rprr")


ROBOTS = {
    "dh_panda": panda,
    "dh_paper_arm": paper_arm,
    "urdf_example_arm7": example_arm7,
    "tree_prismatic": _prismatic_chain,
    "mujoco_paper_arm": lambda: MujocoRobot.from_chain(paper_arm()),
    "mujoco_panda": lambda: MujocoRobot.from_chain(panda()),
}


@pytest.fixture(params=sorted(ROBOTS))
def robot(request: pytest.FixtureRequest) -> Robot:
    return ROBOTS[request.param]()


def _q(robot: Robot, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(
        np.maximum(robot.limits.q_min, -np.pi), np.minimum(robot.limits.q_max, np.pi)
    )


def test_implements_the_protocol(robot: Robot) -> None:
    assert isinstance(robot, Robot)
    assert not isinstance(object(), Robot)


def test_pose_jacobian_is_the_derivative_of_the_pose(robot: Robot) -> None:
    # linear rows: ∂p/∂q_j; angular rows: rotvec(R(q + h e_j) R(q - h e_j)ᵀ) / (2 h), world axes
    rng = np.random.default_rng(31)
    h = 1e-6  # error O(h²) ~ 1e-12, rounding ε/h ~ 1e-10
    for _ in range(5):
        q = _q(robot, rng)
        jac = robot.pose_jacobian(q)
        assert jac.shape == (6, robot.n)
        lin = central_difference(robot.position, q, h).T
        ang = np.empty((3, robot.n))
        for j in range(robot.n):
            e = np.zeros(robot.n)
            e[j] = h
            rot = robot.pose(q + e)[:3, :3] @ robot.pose(q - e)[:3, :3].T
            ang[:, j] = Rotation.from_matrix(rot).as_rotvec() / (2 * h)
        np.testing.assert_allclose(jac[:3], lin, rtol=0, atol=1e-8)
        np.testing.assert_allclose(jac[3:], ang, rtol=0, atol=1e-8)


def test_position_rows_are_consistent(robot: Robot) -> None:
    rng = np.random.default_rng(32)
    q = _q(robot, rng)
    pose, jac6 = robot.pose(q), robot.pose_jacobian(q)
    np.testing.assert_allclose(pose[3], [0, 0, 0, 1], atol=0)
    np.testing.assert_allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(robot.position(q), pose[:3, 3], atol=1e-15)
    np.testing.assert_allclose(robot.jacobian(q), jac6[:3], atol=1e-15)
    x, jac, w, grad = robot.kinematics(q)
    np.testing.assert_allclose(x, pose[:3, 3], atol=1e-15)
    np.testing.assert_allclose(jac, jac6[:3], atol=1e-15)
    assert w == pytest.approx(np.sqrt(np.linalg.det(jac @ jac.T)), rel=1e-9)
    assert grad.shape == (robot.n,) and robot.hessian(q).shape == (robot.n, 3, robot.n)


def test_mujoco_panda_pose_matches_the_urdf_panda_flange() -> None:
    # Franka's URDF frames follow its DH table: panda_link8 is the DH flange.
    urdf = from_urdf(_panda_urdf(), "panda_link8", a_max=10.0)
    mj = MujocoRobot.from_chain(panda())
    rng = np.random.default_rng(33)
    for _ in range(20):
        q = _q(urdf, rng)
        np.testing.assert_allclose(mj.pose(q), urdf.pose(q), rtol=0, atol=1e-12)
        np.testing.assert_allclose(mj.pose_jacobian(q), urdf.pose_jacobian(q), rtol=0, atol=1e-12)


def test_qp_controller_steps_a_urdf_robot_inside_its_box() -> None:
    robot = example_arm7()
    config = ControllerConfig(dt=0.01, damping=0.01)
    ctrl = QPController(robot, config)
    q, v = np.full(7, 0.4), np.zeros(7)
    # small command: no bound active, so the QP is the closed form (weighted priority)
    u = np.array([0.001, -0.002, 0.001])  # [m/s]
    res = ctrl.step(q, v, u)
    assert res.box.contains(res.v) and np.all(np.isfinite(res.v))
    assert not res.active.any()
    np.testing.assert_allclose(res.v, dls_step(robot.jacobian(q), u, 0.01), rtol=0, atol=1e-6)
    # a fast command: the box (a_max dt from rest) binds, the command stays inside it
    res = ctrl.step(q, v, np.array([2.0, 0.0, -1.0]))
    assert res.box.contains(res.v) and np.all(np.isfinite(res.v)) and res.active.any()
    # a closed loop of 100 steps stays inside every step's box and approaches the target
    target = robot.position(q) + np.array([0.02, -0.01, 0.01])  # [m]
    for _ in range(100):
        res = ctrl.step(q, v, 5.0 * (target - robot.position(q)))  # gain [1/s]
        assert res.box.contains(res.v)
        q, v = q + res.v * config.dt, res.v
    assert np.linalg.norm(target - robot.position(q)) < 1e-3  # [m]
