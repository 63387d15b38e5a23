"""URDF chains (qpik.robots.urdf, qpik.robots.tree): against pinocchio, derivatives, errors."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from importlib import metadata
from pathlib import Path
from types import FunctionType

import numpy as np
import pytest
from conftest import central_difference

from qpik.compiled import tree_kernels
from qpik.errors import ConfigError, LimitsError, MissingDependencyError
from qpik.robots import (
    UrdfError,
    UrdfRobot,
    example_arm7,
    from_table,
    from_urdf,
    from_urdf_string,
    urdf_robot_from_table,
)

pin = pytest.importorskip("pinocchio")

EXAMPLE = Path(__file__).resolve().parents[1] / "qpik" / "data" / "example_arm7.urdf"
TOL_PIN = 1e-9  # [m], [rad], [m/rad], [1]: two double-precision evaluations of the same model
N_CONFIGS = 50


def panda_urdf() -> Path:
    """The Panda URDF shipped in the example-robot-data package."""
    files = metadata.files("example-robot-data") or []
    found = [f for f in files if str(f).endswith("panda_description/urdf/panda.urdf")]
    assert found, "example-robot-data ships panda_description/urdf/panda.urdf"
    return Path(str(found[0].locate()))


def pin_pose_jacobian(model, frame: str, names, q: np.ndarray):
    """Pinocchio's pose (4, 4) and LOCAL_WORLD_ALIGNED Jacobian (6, n) of ``frame``, columns in
    the order of ``names``; continuous joints take ``(cos q, sin q)``, other joints stay at
    pinocchio's neutral configuration."""
    data = model.createData()
    qp = pin.neutral(model)
    cols = []
    for name, qi in zip(names, q, strict=True):
        joint = model.joints[model.getJointId(name)]
        if joint.nq == 2:  # unbounded revolute
            qp[joint.idx_q : joint.idx_q + 2] = math.cos(qi), math.sin(qi)
        else:
            qp[joint.idx_q] = qi
        cols.append(joint.idx_v)
    fid = model.getFrameId(frame)
    pin.forwardKinematics(model, data, qp)
    pin.updateFramePlacements(model, data)
    jac = pin.computeFrameJacobian(model, data, qp, fid, pin.LOCAL_WORLD_ALIGNED)
    return data.oMf[fid].homogeneous.copy(), jac[:, cols]


def draw_q(robot: UrdfRobot, rng: np.random.Generator) -> np.ndarray:
    """Uniform in the position limits; ``[-2π, 2π]`` for a continuous joint."""
    lo = np.maximum(robot.limits.q_min, -2 * np.pi)
    hi = np.minimum(robot.limits.q_max, 2 * np.pi)
    return rng.uniform(lo, hi)


def max_error_vs_pinocchio(robot: UrdfRobot, model, rng: np.random.Generator) -> float:
    worst = 0.0
    for _ in range(N_CONFIGS):
        q = draw_q(robot, rng)
        pose, jac = robot.pose_and_jacobian(q)
        pose_ref, jac_ref = pin_pose_jacobian(model, robot.tip_link, robot.joint_names, q)
        worst = max(worst, np.abs(pose - pose_ref).max(), np.abs(jac - jac_ref).max())
    return worst


# ---------------------------------------------------------------- small URDFs written here
def _joint(name, kind, parent, child, xyz="0 0 0", rpy="0 0 0", axis=None, limit=None) -> str:
    axis_el = f'<axis xyz="{axis}"/>' if axis is not None else ""
    limit_el = f"<limit {limit}/>" if limit is not None else ""
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{xyz}" rpy="{rpy}"/>{axis_el}{limit_el}</joint>'
    )


SKEW = " ".join(f"{v:.17g}" for v in np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8]))
LIM = 'lower="-2.5" upper="2.0" velocity="1.5" effort="10"'
JOINTS = {
    "mount": ("fixed", "world", "pedestal", "0.1 -0.2 0.3", "0.1 -0.2 0.3", None, None),
    "j1": ("revolute", "pedestal", "l1", "0 0 0.2", "0.4 0 -0.3", SKEW, LIM),
    "slide": ("prismatic", "l1", "l2", "0.05 0 0.1", "0 0.2 0", "0 1 0", LIM),
    "spin": ("continuous", "l2", "l3", "0 0.1 0.05", "0 0 0", "0 0 1", 'velocity="3" effort="2"'),
    "elbow_mount": ("fixed", "l3", "l3b", "0.02 0 0.15", "0 -0.6 0", None, None),
    "j4": ("revolute", "l3b", "l4", "0.12 0 0", "0.3 0.2 0.1", "-1 0 0", LIM),
    "flange": ("fixed", "l4", "flange_link", "0 0 0.08", "0 0 0", None, None),
    "tool": ("fixed", "flange_link", "tcp", "0.01 0 0.1", "0.5 -0.4 1.2", None, None),
    "side": ("revolute", "pedestal", "side_link", "0 0.1 0", "0 0 0", "0 0 1", LIM),
    "free": ("floating", "side_link", "floater", "0 0 0", "0 0 0", None, None),
}


def small_urdf(**changes: tuple | None) -> str:
    """The test tree (world → ... → tcp, with a side branch), with joints replaced or removed."""
    joints = {**JOINTS, **changes}
    links = {"world"} | {j[2] for j in joints.values() if j is not None}
    body = "".join(f'<link name="{name}"/>' for name in sorted(links))
    body += "".join(_joint(k, *j) for k, j in joints.items() if j is not None)
    return f'<robot name="small">{body}</robot>'


def small_robot(**kwargs) -> UrdfRobot:
    return from_urdf_string(small_urdf(), "tcp", a_max=5.0, **kwargs)


# ------------------------------------------------------------------------ against pinocchio
def test_example_arm_matches_pinocchio() -> None:
    robot = example_arm7()
    model = pin.buildModelFromUrdf(str(EXAMPLE))
    assert robot.n == 7 and robot.tip_link == "tool" and robot.base_link == "base_link"
    assert max_error_vs_pinocchio(robot, model, np.random.default_rng(11)) < TOL_PIN


@pytest.mark.parametrize("tip", ["panda_hand", "panda_hand_tcp"])
def test_panda_urdf_matches_pinocchio(tip: str) -> None:
    path = panda_urdf()
    robot = from_urdf(path, tip, a_max=10.0)
    assert robot.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    model = pin.buildModelFromUrdf(str(path))  # also has the two prismatic finger joints
    assert max_error_vs_pinocchio(robot, model, np.random.default_rng(12)) < TOL_PIN


def test_prismatic_continuous_fixed_and_rotated_tool_match_pinocchio() -> None:
    robot = small_robot()
    assert robot.joint_names == ("j1", "slide", "spin", "j4")
    assert list(robot.prismatic) == [False, True, False, False]
    model = pin.buildModelFromXML(small_urdf(free=None))  # pinocchio: no floating child joint
    assert max_error_vs_pinocchio(robot, model, np.random.default_rng(13)) < TOL_PIN


def test_closed_form_of_a_revolute_then_prismatic_chain() -> None:
    # base → revolute about z → prismatic along the rotated x: x = (L + s)(cos θ, sin θ, h)
    text = (
        '<robot name="rp"><link name="a"/><link name="b"/><link name="c"/>'
        + _joint("turn", "revolute", "a", "b", "0 0 0.3", axis="0 0 1", limit=LIM)
        + _joint("reach", "prismatic", "b", "c", "0.2 0 0", axis="1 0 0", limit=LIM)
        + "</robot>"
    )
    robot = from_urdf_string(text, "c", a_max=1.0)
    theta, s = 0.7, 0.15
    c, si = math.cos(theta), math.sin(theta)
    np.testing.assert_allclose(robot.position([theta, s]), [0.35 * c, 0.35 * si, 0.3], atol=1e-15)
    jac = robot.pose_jacobian([theta, s])
    expected = [[-0.35 * si, c], [0.35 * c, si], [0, 0], [0, 0], [0, 0], [1, 0]]
    np.testing.assert_allclose(jac, expected, atol=1e-15)


def test_base_link_gives_the_pose_relative_to_it() -> None:
    full = small_robot()
    upper = from_urdf_string(small_urdf(), "l2", a_max=5.0)  # world → l2: j1, slide
    lower = from_urdf_string(small_urdf(), "tcp", a_max=5.0, base="l2")  # l2 → tcp
    assert lower.joint_names == ("spin", "j4") and lower.base_link == "l2"
    rng = np.random.default_rng(14)
    for _ in range(10):
        q = draw_q(full, rng)
        expected = np.linalg.inv(upper.pose(q[:2])) @ full.pose(q)
        np.testing.assert_allclose(lower.pose(q[2:]), expected, atol=1e-13)


def test_axis_is_normalised() -> None:
    text = small_urdf(j1=("revolute", "pedestal", "l1", "0 0 0.2", "0.4 0 -0.3", "0.6 -1 1.6", LIM))
    skewed, unit = from_urdf_string(text, "tcp", a_max=1.0), small_robot()
    q = np.array([0.3, 0.1, -1.0, 0.5])
    np.testing.assert_allclose(skewed.pose_jacobian(q), unit.pose_jacobian(q), atol=1e-15)


# ------------------------------------------------------------------------------ derivatives
@pytest.mark.parametrize("which", ["example_arm7", "small"])
def test_hessian_and_manipulability_gradient_match_finite_differences(which: str) -> None:
    robot = example_arm7() if which == "example_arm7" else small_robot()
    rng = np.random.default_rng(15)
    h = 1e-5  # truncation h²/6·|J'''| ~ 2e-11 and rounding ε|J|/h ~ 2e-11 (conftest)
    for _ in range(10):
        q = draw_q(robot, rng)
        hess_fd = central_difference(robot.jacobian, q, h)
        np.testing.assert_allclose(robot.hessian(q), hess_fd, rtol=0, atol=1e-8)
        grad_fd = central_difference(robot.manipulability, q, h)
        np.testing.assert_allclose(robot.manipulability_gradient(q), grad_fd, rtol=0, atol=1e-8)
        x, jac, w, grad = robot.kinematics(q)
        np.testing.assert_array_equal(x, robot.position(q))
        np.testing.assert_array_equal(jac, robot.jacobian(q))
        assert w == pytest.approx(robot.manipulability(q), rel=1e-12)
        np.testing.assert_allclose(grad, robot.manipulability_gradient(q), rtol=0, atol=1e-15)


def test_compiled_and_plain_kernels_agree() -> None:
    pytest.importorskip("numba")
    rng = np.random.default_rng(16)
    assert isinstance(tree_kernels.plain_kernels().pose_jacobian, FunctionType)  # plain Python
    assert not isinstance(tree_kernels.compiled_kernels().pose_jacobian, FunctionType)  # numba
    for compiled in (example_arm7(compiled=True), small_robot(compiled=True)):
        plain = compiled.with_kernels(False)
        assert compiled.compiled and not plain.compiled
        for _ in range(20):
            q = draw_q(compiled, rng)
            for method in ("pose", "pose_jacobian", "hessian", "manipulability_gradient"):
                a, b = getattr(compiled, method)(q), getattr(plain, method)(q)
                np.testing.assert_allclose(a, b, rtol=0, atol=1e-12, err_msg=method)


def test_reach_bounds_the_distance_from_the_base() -> None:
    rng = np.random.default_rng(17)
    for robot in (example_arm7(), small_robot()):
        reach, centre = robot.reach(), robot.base[:3, 3]
        dist = max(np.linalg.norm(robot.position(draw_q(robot, rng)) - centre) for _ in range(50))
        assert 0.0 < dist <= reach


# ---------------------------------------------------------------------------------- limits
def test_limits_come_from_the_file_and_the_arguments() -> None:
    joints = [j for j in ET.parse(EXAMPLE).getroot().iter("joint") if j.get("type") != "fixed"]
    lim = [j.find("limit").attrib for j in joints]
    robot = example_arm7(a_max=np.arange(1.0, 8.0), j_max=500.0)
    np.testing.assert_array_equal(robot.limits.q_min, [float(x["lower"]) for x in lim])
    np.testing.assert_array_equal(robot.limits.q_max, [float(x["upper"]) for x in lim])
    np.testing.assert_array_equal(robot.limits.v_max, [float(x["velocity"]) for x in lim])
    np.testing.assert_array_equal(robot.limits.a_max, np.arange(1.0, 8.0))
    np.testing.assert_array_equal(robot.limits.j_max, np.full(7, 500.0))
    small = small_robot()
    assert small.limits.q_min[2] == -np.inf and small.limits.q_max[2] == np.inf  # continuous
    assert small.limits.v_max[2] == 3.0 and small.limits.j_max is None


def test_with_limits_keeps_the_chain() -> None:
    robot = example_arm7()
    other = robot.with_limits(robot.limits.with_overrides(v_max=0.5))
    assert isinstance(other, UrdfRobot) and other.tip_link == "tool"
    assert np.all(other.limits.v_max == 0.5) and not np.all(robot.limits.v_max == 0.5)
    q = np.full(7, 0.3)
    np.testing.assert_array_equal(other.pose(q), robot.pose(q))


# ---------------------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    ("changes", "kwargs", "message"),
    [
        ({}, {"tip": "gripper"}, r"tip='gripper' is not a link of URDF <string>; its links"),
        ({}, {"base": "plinth"}, r"base='plinth' is not a link of URDF <string>"),
        ({}, {"base": "side_link"}, r"tip='tcp' is not reachable from base='side_link'"),
        ({}, {"tip": "pedestal"}, r"no moving joint between base='world' and tip='pedestal'"),
        ({}, {"tip": "floater"}, r"joint 'free' of URDF <string> has type 'floating'"),
        (
            {"spin": ("planar", "l2", "l3", "0 0 0", "0 0 0", "0 0 1", None)},
            {},
            r"joint 'spin' of URDF <string> has type 'planar'",
        ),
        (
            {"j4": ("revolute", "l3b", "l4", "0 0 0", "0 0 0", "1 0 0", None)},
            {},
            r"joint 'j4' \(revolute\) of URDF <string>, line 1 has no <limit velocity=...>",
        ),
        (
            {"j4": ("revolute", "l3b", "l4", "0 0 0", "0 0 0", "1 0 0", 'velocity="0" lower="0"')},
            {},
            r"joint 'j4' \(revolute\) .*<limit velocity> must be finite and > 0 \[rad/s\], got 0",
        ),
        (
            {"slide": ("prismatic", "l1", "l2", "0 0 0", "0 0 0", "0 1 0", 'velocity="1"')},
            {},
            r"joint 'slide' \(prismatic\) .* has no <limit lower=... upper=...> \[m\]",
        ),
        (
            {
                "j1": (
                    "revolute",
                    "pedestal",
                    "l1",
                    "0 0 0",
                    "0 0 0",
                    "0 0 1",
                    'lower="1" upper="-1" velocity="1"',
                )
            },
            {},
            r"joint 'j1' \(revolute\) .*lower> must be <= upper \[rad\], got lower=1.0",
        ),
        (
            {"spin": ("continuous", "l2", "l3", "0 0 0", "0 0 0", "0 0 1", None)},
            {},
            r"joint 'spin' \(continuous\) of URDF <string>, line 1 has no <limit velocity=...>",
        ),
        (
            {"j4": ("revolute", "l3b", "l4", "0 0 0", "0 0 0", "0 0 0", LIM)},
            {},
            r"joint 'j4' of URDF <string>, line 1: <axis xyz> must be a non-zero 3-vector",
        ),
    ],
)
def test_errors_name_the_link_or_joint(changes: dict, kwargs: dict, message: str) -> None:
    args = {"tip": "tcp", **kwargs}
    with pytest.raises(UrdfError, match=message) as info:
        from_urdf_string(small_urdf(**changes), args.pop("tip"), a_max=1.0, **args)
    assert "\n" not in str(info.value)


def test_mimic_and_non_tree_and_file_errors(tmp_path: Path) -> None:
    mimic = small_urdf().replace(
        '<axis xyz="-1 0 0"/>', '<axis xyz="-1 0 0"/><mimic joint="j1" multiplier="2"/>'
    )
    with pytest.raises(UrdfError, match=r"joint 'j4' of URDF <string> mimics joint 'j1'"):
        from_urdf_string(mimic, "tcp", a_max=1.0)
    twice = small_urdf().replace("</robot>", _joint("again", "fixed", "world", "l4") + "</robot>")
    with pytest.raises(UrdfError, match=r"link 'l4' .* is the child of two joints"):
        from_urdf_string(twice, "tcp", a_max=1.0)
    with pytest.raises(UrdfError, match=r"urdf='.*nowhere.urdf': no such file"):
        from_urdf(tmp_path / "nowhere.urdf", "tcp", a_max=1.0)
    with pytest.raises(UrdfError, match=r"qpik ships no file 'nope.urdf'; shipped URDF: \["):
        from_urdf("qpik:nope.urdf", "tool", a_max=1.0)
    bad = tmp_path / "bad.urdf"
    bad.write_text('<robot name="x"><joint name="j" type="fixed"></joint></robot>')
    with pytest.raises(UrdfError, match=r"joint 'j' of URDF .*bad.urdf, line 1 has no <parent"):
        from_urdf(bad, "tcp", a_max=1.0)
    with pytest.raises(LimitsError, match=r"a_max must be finite and > 0"):
        example_arm7(a_max=-1.0)
    with pytest.raises(LimitsError, match=r"a_max must be a scalar or have shape \(7,\)"):
        example_arm7(a_max=[1.0, 2.0])


def test_compiled_without_numba_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(tree_kernels, "HAVE_NUMBA", False)
    with pytest.raises(MissingDependencyError, match=r"pip install 'qpik\[fast\]'"):
        example_arm7(compiled=True)
    assert not example_arm7().compiled  # the default falls back to the plain kernels


# ----------------------------------------------------------------------------- config table
def test_config_table_builds_the_example_arm() -> None:
    spec = {"urdf": "qpik:example_arm7.urdf", "tip": "flange", "a_max": 8.0, "j_max": 400.0}
    robot = from_table(spec)
    assert isinstance(robot, UrdfRobot) and robot.tip_link == "flange" and robot.n == 7
    assert np.all(robot.limits.a_max == 8.0) and np.all(robot.limits.j_max == 400.0)
    named = urdf_robot_from_table({**spec, "base": "base_link", "name": "arm"})
    assert named.name == "arm"
    stretched = robot.position(np.zeros(7))  # straight up: 0.1575 + ... + 0.045 m
    np.testing.assert_allclose(stretched, [0.0, 0.0, 1.306], atol=1e-12)


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ({"tip": "tool", "a_max": 1.0, "v_max": 1.0}, r"unknown key\(s\) \['v_max'\]"),
        ({"a_max": 1.0}, r"robot.tip is required with robot.urdf"),
        ({"tip": "tool"}, r"robot.a_max is required with robot.urdf"),
        ({"tip": 3, "a_max": 1.0}, r"robot.tip must be a string, got 3"),
        ({"tip": "hand", "a_max": 1.0}, r"robot: tip='hand' is not a link of URDF"),
        ({"tip": "tool", "a_max": "fast"}, r"robot: a_max must be numeric.*got 'fast'"),
    ],
)
def test_config_table_errors_name_the_field(spec: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message) as info:
        from_table({"urdf": "qpik:example_arm7.urdf", **spec})
    assert "\n" not in str(info.value)


def test_scenario_builds_and_checks_a_urdf_robot() -> None:
    from qpik.sim.scenario import Scenario

    robot_table = {"urdf": "qpik:example_arm7.urdf", "tip": "tool", "a_max": 10.0}
    trajectory = {"kind": "ellipse", "start": [0.55, 0.1, 0.8], "semi_axes": [0.05, 0.03]}
    home = {"q_home": [0.0, 0.5, 0.0, -1.2, 0.0, 0.8, 0.0]}  # [rad]
    data = {"robot": robot_table, "trajectory": trajectory, "cold_start": home}
    robot = Scenario.from_dict(data).build_robot()
    assert isinstance(robot, UrdfRobot) and robot.tip_link == "tool"
    # reach: Σ‖t(M_i)‖ from joint 1 = 1.306 - 0.1575 + 0.12 m; 2 m away is out of it
    far = {**trajectory, "start": [2.0, 0.0, 0.8]}
    with pytest.raises(ConfigError, match=r"beyond its reach 1.26"):
        Scenario.from_dict({**data, "trajectory": far})
