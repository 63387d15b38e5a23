"""MujocoRobot: controller kinematics derived from a MuJoCo model (a user's MJCF)."""

from __future__ import annotations

import sys

import mujoco
import numpy as np
import pytest
from conftest import central_difference, random_q

from qpik.errors import ConfigError, InvalidInputError
from qpik.robots import DHChain
from qpik.robots.mjcf import MissingDependencyError, to_mjcf
from qpik.robots.mujoco import MujocoRobot, robot_from_table
from qpik.sim.plants import MujocoPlant
from qpik.sim.scenario import Scenario

EXAMPLE = "qpik:example_arm.xml"
ARM_JOINTS = ["shoulder_pan", "shoulder_lift", "elbow", "wrist_pitch", "wrist_yaw"]
LIMITS = {"v_max": 1.0, "a_max": 10.0}  # [rad/s], [rad/s²]

# MuJoCo and DHChain evaluate the same products of rotations in float64 from numbers written
# with 17 significant digits: they agree to rounding (~1e-15); 1e-9 catches any real mismatch.
TWIN_TOL = 1e-9  # [m], [m/rad], [m/rad²], [m³], [m³/rad]
# Central differences at h = 1e-6 rad: truncation h²/6·|f'''| ~ 1e-13 and rounding
# ε·|f|/h ~ 1e-10 for |f| ≲ 1 (m, m/rad on a 0.7 m arm); 1e-7 leaves a wide margin.
FD_STEP = 1e-6  # [rad]
FD_TOL = 1e-7  # [m/rad], [m/rad²], [m³/rad]


@pytest.fixture(scope="module")
def example() -> MujocoRobot:
    return MujocoRobot.from_file(EXAMPLE, ARM_JOINTS, "ee", limits=LIMITS)


def _random_q(robot: MujocoRobot, seed: int) -> np.ndarray:
    return random_q(robot, np.random.default_rng(seed), margin=0.1)  # type: ignore[arg-type]


def test_twin_of_dh_chain_matches_chain_kinematics(builtin_arm: DHChain) -> None:
    robot = MujocoRobot.from_chain(builtin_arm)
    rng = np.random.default_rng(30)
    for q in [random_q(builtin_arm, rng) for _ in range(4)]:
        x, jac, w, grad = robot.kinematics(q)
        x_c, jac_c, w_c, grad_c = builtin_arm.kinematics(q)
        np.testing.assert_allclose(x, x_c, rtol=0, atol=TWIN_TOL)
        np.testing.assert_allclose(jac, jac_c, rtol=0, atol=TWIN_TOL)
        np.testing.assert_allclose(robot.hessian(q), builtin_arm.hessian(q), rtol=0, atol=TWIN_TOL)
        assert w == pytest.approx(w_c, abs=TWIN_TOL)
        np.testing.assert_allclose(grad, grad_c, rtol=0, atol=TWIN_TOL)
    assert robot.limits == builtin_arm.limits


@pytest.mark.parametrize("order", ["model", "reversed"])
def test_example_arm_derivatives_match_finite_differences(order: str) -> None:
    # The user may list the joints in any order: the Hessian uses ancestry, not list order.
    joints = ARM_JOINTS if order == "model" else ARM_JOINTS[::-1]
    robot = MujocoRobot.from_file(EXAMPLE, joints, limits=LIMITS)
    for seed in (31, 32, 33):
        q = _random_q(robot, seed)
        jac_fd = central_difference(robot.position, q, FD_STEP).T  # (3, n)
        np.testing.assert_allclose(robot.jacobian(q), jac_fd, rtol=0, atol=FD_TOL)
        hess_fd = central_difference(robot.jacobian, q, FD_STEP)  # (n, 3, n)
        np.testing.assert_allclose(robot.hessian(q), hess_fd, rtol=0, atol=FD_TOL)
        grad_fd = central_difference(robot.manipulability, q, FD_STEP)
        np.testing.assert_allclose(robot.manipulability_gradient(q), grad_fd, rtol=0, atol=FD_TOL)
        _, _, w, grad = robot.kinematics(q)
        assert w == pytest.approx(robot.manipulability(q), abs=1e-15)
        np.testing.assert_allclose(grad, robot.manipulability_gradient(q), rtol=0, atol=1e-15)


def test_hessian_contracts_to_mujoco_jac_dot(example: MujocoRobot) -> None:
    # An independent check of H: MuJoCo's own J̇ = Σ_i H_i q̇_i from mj_jacDot. Both are exact
    # formulas in float64 on a 0.7 m arm at |q̇| <= 1 rad/s: they agree to rounding (~1e-15).
    model, data = example.model, mujoco.MjData(example.model)
    rng = np.random.default_rng(34)
    dof = example.chain.dof
    for seed in (35, 36):
        q = _random_q(example, seed)
        qd = rng.uniform(-1.0, 1.0, example.n)
        data.qpos[example.chain.qpos] = q
        data.qvel[dof] = qd
        mujoco.mj_forward(model, data)
        jdot = np.zeros((3, model.nv))
        site = example.chain.site
        body = int(model.site_bodyid[site])
        mujoco.mj_jacDot(model, data, jdot, None, data.site_xpos[site], body)
        expected = np.einsum("iab,i->ab", example.hessian(q), qd)
        np.testing.assert_allclose(jdot[:, dof], expected, rtol=0, atol=1e-12)


def test_default_joints_limits_and_reach(example: MujocoRobot) -> None:
    robot = MujocoRobot.from_file(EXAMPLE, limits=LIMITS)  # joints: every hinge up to "ee"
    assert robot.joint_names == tuple(ARM_JOINTS)  # the finger (a slide, off the path) is not
    np.testing.assert_array_equal(robot.limits.q_min, [-2.9, -2.0, -2.5, -2.0, -2.5])  # jnt_range
    np.testing.assert_array_equal(robot.limits.q_max, [2.9, 2.0, 2.5, 2.0, 2.5])
    np.testing.assert_array_equal(robot.limits.v_max, np.full(5, 1.0))
    base = robot.base[:3, 3]
    rng = np.random.default_rng(37)
    dist = [np.linalg.norm(robot.position(random_q(robot, rng)) - base) for _ in range(50)]
    assert max(dist) <= robot.reach() + 1e-12
    # anchors: pan (0, 0, 0.10) -> lift (0.06 up) -> elbow 0.25 -> pitch 0.22 -> yaw 0.06 -> ee 0.08
    assert robot.reach() == pytest.approx(0.06 + 0.25 + 0.22 + 0.06 + 0.08, abs=1e-12)
    np.testing.assert_allclose(base, [0.0, 0.0, 0.1], rtol=0, atol=1e-15)


def test_unlimited_joint_gets_infinite_range() -> None:
    xml = to_mjcf(_chain_with_unlimited_joint())
    robot = MujocoRobot.from_xml(xml, limits=LIMITS)
    assert np.isinf(robot.limits.q_min[1]) and np.isinf(robot.limits.q_max[1])


def _chain_with_unlimited_joint() -> DHChain:
    from qpik.robots import JointLimits

    lim = JointLimits.create(3, [-1.0, -np.inf, -1.0], [1.0, np.inf, 1.0], 1.0, 10.0)
    return DHChain([(0.1, 0.0, np.pi / 2), (0.0, 0.2, 0.0), (0.0, 0.1, 0.0)], lim)


_BRANCHED = """
<mujoco>
  <worldbody>
    <body name="a"><joint name="j1" type="hinge" axis="0 0 1"/><geom size="0.02" mass="1"/>
      <body name="b" pos="0.2 0 0"><joint name="j2" type="hinge" axis="0 1 0"/>
        <geom size="0.02" mass="1"/><site name="ee" pos="0.1 0 0"/></body>
      <body name="c" pos="0 0.2 0"><joint name="side" type="hinge" axis="0 1 0"/>
        <geom size="0.02" mass="1"/></body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"joints": ["j1", "nope"]}, r"'nope' is not a joint of the model; its joints: \['j1'"),
        ({"joints": ["j1", "side"]}, r"'side' does not move site 'ee'.*\['j1', 'j2'\]"),
        ({"joints": ["j1", "j1"]}, "distinct"),
        ({"site": "tool"}, r"site='tool' is not a site of the model; its sites: \['ee'\]"),
        ({"limits": {"v_max": 1.0}}, r"missing \['a_max'\]"),
        ({"limits": {**LIMITS, "speed": 1.0}}, r"unknown key\(s\) \['speed'\]"),
    ],
)
def test_model_errors_name_the_value_and_the_choices(kwargs: dict, match: str) -> None:
    args = {"joints": None, "site": "ee", "limits": LIMITS, **kwargs}
    with pytest.raises(InvalidInputError, match=match):
        MujocoRobot.from_xml(_BRANCHED, args["joints"], args["site"], limits=args["limits"])


def test_slide_joint_is_rejected() -> None:
    with pytest.raises(InvalidInputError, match="'finger_slide' is a mjJNT_SLIDE joint"):
        MujocoRobot.from_file(EXAMPLE, [*ARM_JOINTS, "finger_slide"], limits=LIMITS)


def test_robot_table_errors_are_config_errors(tmp_path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ConfigError, match=r"qpik ships no file 'nope.xml'.*example_arm.xml"):
        robot_from_table({"mjcf": "qpik:nope.xml", "limits": LIMITS})
    with pytest.raises(ConfigError, match="no such file"):
        robot_from_table({"mjcf": str(tmp_path / "missing.xml"), "limits": LIMITS})
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['dh'\]"):
        robot_from_table({"mjcf": EXAMPLE, "dh": [], "limits": LIMITS})
    with pytest.raises(ConfigError, match=r"robot\.joints must be a list"):
        robot_from_table({"mjcf": EXAMPLE, "joints": "elbow", "limits": LIMITS})
    # a relative path is taken from the working directory
    (tmp_path / "arm.xml").write_text(to_mjcf(_chain_with_unlimited_joint()))
    monkeypatch.chdir(tmp_path)
    assert robot_from_table({"mjcf": "arm.xml", "limits": LIMITS}).n == 3


def test_scenario_with_user_mjcf_builds_a_mujoco_robot() -> None:
    sc = Scenario.from_toml(_data("example_arm.toml"))
    robot = sc.build_robot()
    assert isinstance(robot, MujocoRobot)
    assert robot.joint_names == tuple(ARM_JOINTS)
    bad = sc.model_dump()
    bad["trajectory"]["start"] = [0.9, 0.0, 0.2]  # beyond the 0.67 m reach
    with pytest.raises(ConfigError, match=r"beyond its reach 0\.67 m"):
        Scenario.from_dict(bad)


def _data(name: str) -> str:
    from importlib import resources

    return str(resources.files("qpik") / "data" / name)


def test_missing_mujoco_gives_install_hint(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setitem(sys.modules, "mujoco", None)  # `import mujoco` now raises ImportError
    hint = r"pip install 'qpik\[mujoco\]'"
    with pytest.raises(MissingDependencyError, match=hint):
        MujocoRobot.from_file(EXAMPLE, limits=LIMITS)
    with pytest.raises(MissingDependencyError, match=hint):
        MujocoPlant(_chain_with_unlimited_joint())
    with pytest.raises(MissingDependencyError, match=hint):  # not wrapped into a ConfigError
        Scenario.from_toml(_data("example_arm.toml"))
