"""MJCF export: MuJoCo's kinematics of the generated model against our DH kinematics."""

from __future__ import annotations

import sys
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest
from conftest import offset_chain, random_q

from qpik.errors import InvalidInputError, QPIKError
from qpik.robots import DHChain, paper_arm
from qpik.robots.mjcf import (
    EE_SITE,
    MissingDependencyError,
    _quat_wxyz,
    default_gains,
    joint_names,
    load_model,
    to_mjcf,
)

# Both sides compute the same products of rotations in float64 from numbers written with 17
# significant digits; the difference is rounding, ~1e-16 per frame (measured <= 1.2e-15).
# The brief's 1e-9 m (m/rad) leaves a wide margin while catching any misplaced axis or offset.
TOL = 1e-9  # [m] for positions, [m/rad] for Jacobians, [-] for rotation matrices


def _mujoco_kinematics(model: mujoco.MjModel, q: np.ndarray) -> tuple[np.ndarray, ...]:
    """Site ``ee`` position (3,) [m], rotation (3, 3) and translational Jacobian (3, n)."""
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    site = model.site(EE_SITE).id
    jacp = np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jacp, None, site)
    return data.site_xpos[site].copy(), data.site_xmat[site].reshape(3, 3).copy(), jacp


def _assert_mujoco_agrees(chain: DHChain, seed: int, n_configs: int = 5) -> None:
    model = load_model(chain)
    assert model.nq == model.nv == chain.n
    rng = np.random.default_rng(seed)
    for q in [np.zeros(chain.n)] + [random_q(chain, rng) for _ in range(n_configs)]:
        x, rot, jac = _mujoco_kinematics(model, q)
        t = chain.transform(q)
        np.testing.assert_allclose(x, t[:3, 3], rtol=0, atol=TOL)
        np.testing.assert_allclose(rot, t[:3, :3], rtol=0, atol=TOL)
        np.testing.assert_allclose(jac, chain.jacobian(q), rtol=0, atol=TOL)


def test_builtin_arm_kinematics_match_mujoco(builtin_arm: DHChain) -> None:
    _assert_mujoco_agrees(builtin_arm, seed=20)


def test_custom_chain_kinematics_match_mujoco(custom_chain: DHChain) -> None:
    # offsets on every joint, a zero-length link, rotated base and tool, an unlimited joint
    _assert_mujoco_agrees(custom_chain, seed=21)


def test_joint_names_and_ranges_follow_the_chain(custom_chain: DHChain) -> None:
    model = load_model(custom_chain)
    names = joint_names(custom_chain)
    assert names == ("joint1", "joint2", "joint3", "joint4", "joint5")
    assert [model.joint(i).name for i in range(model.njnt)] == list(names)
    assert all(model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)
    lim = custom_chain.limits
    finite = np.isfinite(lim.q_min) & np.isfinite(lim.q_max)
    np.testing.assert_array_equal(model.jnt_limited.astype(bool), finite)  # joint 3: ±inf
    np.testing.assert_array_equal(model.jnt_range[finite, 0], lim.q_min[finite])
    np.testing.assert_array_equal(model.jnt_range[finite, 1], lim.q_max[finite])


def test_bodies_have_positive_mass_and_inertia(builtin_arm: DHChain) -> None:
    model = load_model(builtin_arm)
    assert model.nbody == builtin_arm.n + 1  # world + one body per link
    assert np.all(model.body_mass[1:] > 0.0)  # [kg]
    assert np.all(model.body_inertia[1:] > 0.0)  # [kg m²], principal moments
    # a few kg to a few tens of kg for the industrial arms, tens of grams for the paper's arm
    total = model.body_mass.sum()  # [kg]
    assert (0.005 < total < 0.1) if builtin_arm.name == "paper_arm" else (5.0 < total < 50.0)


def test_zero_length_link_gets_a_sphere_of_positive_mass(custom_chain: DHChain) -> None:
    radius, density = 0.02, 1000.0  # [m], [kg/m³]
    model = load_model(custom_chain, link_radius=radius, density=density)
    spheres = np.flatnonzero(model.geom_type == mujoco.mjtGeom.mjGEOM_SPHERE)
    assert spheres.size == 1  # the one zero-length link (row 2)
    body = model.geom_bodyid[spheres[0]]
    sphere_mass = density * 4.0 / 3.0 * np.pi * radius**3  # [kg]
    assert model.body_mass[body] == pytest.approx(sphere_mass, rel=1e-12)
    assert np.all(model.body_mass[1:] > 0.0)
    assert np.all(model.body_inertia[1:] > 0.0)


@pytest.mark.parametrize("actuator", ["velocity", "position"])
def test_actuated_models_compile_with_the_given_gains(actuator: str) -> None:
    arm = paper_arm()
    kv, kp = 0.5, [10.0, 20.0, 30.0, 40.0, 50.0]  # [N m s/rad], [N m/rad]
    model = load_model(arm, actuator=actuator, kv=kv, kp=kp)
    assert model.nu == arm.n
    assert list(model.actuator_trnid[:, 0]) == list(range(arm.n))  # actuator i drives joint i
    # MuJoCo's affine actuators: force = gain·ctrl + bias_1·qpos + bias_2·qvel
    if actuator == "velocity":
        np.testing.assert_array_equal(model.actuator_gainprm[:, 0], kv)
        np.testing.assert_array_equal(model.actuator_biasprm[:, 2], -kv)
    else:
        np.testing.assert_array_equal(model.actuator_gainprm[:, 0], kp)
        np.testing.assert_array_equal(model.actuator_biasprm[:, 1], -np.array(kp))
        np.testing.assert_array_equal(model.actuator_biasprm[:, 2], -kv)


@pytest.mark.parametrize("actuator", ["velocity", "position"])
def test_default_servos_track_under_gravity(builtin_arm: DHChain, actuator: str) -> None:
    # 0.5 s of a constant joint-velocity command (velocity servo) or a ramp of joint positions
    # (position servo) at 0.2 rad/s from a pose away from the limits. Default gains
    # (qpik.robots.mjcf.default_gains) bound the gravity error by 0.01 rad/s (velocity) and
    # 4 T · 0.01 = 2e-4 rad plus the ramp lag 4 T · 0.2 rad/s = 4e-3 rad (position), T = 5 ms.
    model = load_model(builtin_arm, actuator=actuator)
    data = mujoco.MjData(model)
    lim = builtin_arm.limits
    q0 = np.clip(np.zeros(builtin_arm.n), lim.q_min + 0.3, lim.q_max - 0.3)
    data.qpos[:] = q0
    rate, steps = 0.2, 500  # [rad/s], timestep 1 ms
    for k in range(steps):
        data.ctrl[:] = rate if actuator == "velocity" else q0 + rate * k * model.opt.timestep
        mujoco.mj_step(model, data)
    assert np.all(np.isfinite(data.qpos))
    if actuator == "velocity":
        np.testing.assert_allclose(data.qvel, rate, rtol=0, atol=0.015)  # [rad/s]
    else:
        ramp = q0 + rate * steps * model.opt.timestep
        np.testing.assert_allclose(data.qpos, ramp, rtol=0, atol=5e-3)  # [rad]


def test_gravity_timestep_and_name_options() -> None:
    arm = paper_arm()
    on = load_model(arm)
    off = load_model(arm, gravity=False, timestep=0.002, name="quiet")
    np.testing.assert_array_equal(on.opt.gravity, [0.0, 0.0, -9.81])  # [m/s²]
    np.testing.assert_array_equal(off.opt.gravity, [0.0, 0.0, 0.0])
    assert on.opt.timestep == 0.001 and off.opt.timestep == 0.002  # [s]
    assert on.nu == 0  # no actuators by default
    assert ET.fromstring(to_mjcf(arm)).get("model") == "paper_arm"
    assert ET.fromstring(to_mjcf(arm, name='a "quoted" <arm>')).get("model") == 'a "quoted" <arm>'


def test_default_gains_are_positive_and_critically_damped_or_more() -> None:
    arm = paper_arm()
    kv, kp = default_gains(arm, link_radius=0.004, density=2700.0)
    assert kv > 0.0 and kp > 0.0
    assert kp == pytest.approx(kv / (4 * 0.005))  # kp = kv / (4 T), T = 5 ms


def test_quaternions_reproduce_rotations_including_half_turns() -> None:
    # Shepperd's branches: the trace branch and each diagonal branch (rotations near π).
    rng = np.random.default_rng(22)
    rotations = [np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1, 1])]
    for _ in range(50):
        q = rng.normal(size=4)
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, q / np.linalg.norm(q))
        rotations.append(mat.reshape(3, 3))
    for rot in rotations:
        quat = _quat_wxyz(rot)
        back = np.zeros(9)
        mujoco.mju_quat2Mat(back, quat)
        assert np.linalg.norm(quat) == pytest.approx(1.0, abs=1e-15)
        np.testing.assert_allclose(back.reshape(3, 3), rot, rtol=0, atol=1e-15)


# ------------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"actuator": "torque"}, r"actuator must be one of \('velocity', 'position'\) or None"),
        ({"actuator": "velocity", "kv": -1.0}, "kv must be > 0"),
        ({"actuator": "velocity", "kv": np.nan}, "kv must be finite"),
        ({"actuator": "position", "kp": [1.0, 2.0]}, r"kp must have shape \(5,\)"),
        ({"density": 0.0}, r"density must be finite and in \(0"),
        ({"link_radius": -0.01}, r"link_radius must be finite and in \(0"),
        ({"timestep": np.inf}, r"timestep must be finite and in \(0"),
    ],
)
def test_bad_options_are_rejected_naming_the_option(kwargs: dict, message: str) -> None:
    with pytest.raises(InvalidInputError, match=message):
        to_mjcf(paper_arm(), **kwargs)


def test_chain_must_be_a_dh_chain() -> None:
    with pytest.raises(InvalidInputError, match="chain must be a DHChain, got str"):
        to_mjcf("ur5")  # type: ignore[arg-type]


def test_missing_mujoco_raises_with_the_install_hint(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "mujoco", None)  # makes `import mujoco` fail
    with pytest.raises(MissingDependencyError, match=r"pip install 'qpik\[mujoco\]'") as info:
        load_model(offset_chain("modified"))
    assert isinstance(info.value, QPIKError) and isinstance(info.value, ImportError)
    assert to_mjcf(paper_arm()).startswith("<mujoco")  # writing MJCF needs no mujoco
