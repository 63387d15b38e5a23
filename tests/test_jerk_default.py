"""The jerk bound is on by default when the robot declares ``j_max``.

``ControllerConfig.use_jerk`` left out (None) bounds the jerk whenever the step gets the
previous acceleration ``a_prev`` and the limits have a ``j_max``; ``false`` turns it off. The
box edges are checked against the jerk interval written out here, and the shipped scenarios,
run with their defaults, against the test's own limit checker on the commanded motion.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import joint_limit_violations

import qpik
from qpik import ControllerConfig, QPController
from qpik.robots.limits import JointLimits
from qpik.sim.scenario import default_scenario_path, load_scenario
from qpik.sim.simulate import simulate

DT = 1e-3  # [s]


def test_the_default_is_follow_the_robot() -> None:
    assert ControllerConfig().use_jerk is None
    assert ControllerConfig(use_jerk=False).use_jerk is False


def test_the_default_box_bounds_the_jerk_when_the_robot_declares_it() -> None:
    """At rest with ``a_prev = 0`` the jerk bound allows ``|v − v_prev| ≤ j_max dt²`` (1e-3 rad/s
    on the paper arm: 1000 rad/s³ at 1 ms), far inside the acceleration bound ``a_max dt``
    (1e-2 rad/s); ``use_jerk = False`` gives the acceleration bound back; without ``a_prev`` the
    default has no jerk state and does not bound it."""
    robot = qpik.robots.paper_arm()
    lim = robot.limits
    assert lim.j_max is not None
    q, v, a = np.full(5, 0.5), np.zeros(5), np.zeros(5)
    default = QPController(robot, ControllerConfig(dt=DT))
    off = QPController(robot, ControllerConfig(dt=DT, use_jerk=False))
    assert np.allclose(default.box(q, v, a).hi, lim.j_max * DT * DT)
    assert np.allclose(off.box(q, v, a).hi, lim.a_max * DT)
    assert np.allclose(default.box(q, v).hi, lim.a_max * DT)
    # the step, not only the box: the compiled path honours the same default
    u = np.array([0.5, 0.0, 0.0])  # [m/s], far more than one step allows
    step_on = default.step(q, v, u, a_prev=a)
    step_off = off.step(q, v, u, a_prev=a)
    assert np.max(np.abs(step_on.v)) <= lim.j_max[0] * DT * DT * (1 + 1e-9)
    assert np.max(np.abs(step_off.v)) > 2 * lim.j_max[0] * DT * DT


def test_a_robot_without_jerk_limits_is_unaffected() -> None:
    robot = qpik.robots.paper_arm()
    lim = robot.limits
    free = robot.with_limits(JointLimits(lim.q_min, lim.q_max, lim.v_max, lim.a_max, None))
    ctrl = QPController(free, ControllerConfig(dt=DT))
    q, v, a = np.full(5, 0.5), np.zeros(5), np.zeros(5)
    assert np.allclose(ctrl.box(q, v, a).hi, free.limits.a_max * DT)


@pytest.mark.parametrize("name", ["default.toml", "example_arm.toml", "urdf_pose.toml"])
def test_shipped_scenarios_have_no_commanded_sample_over_j_max(name: str) -> None:
    """Each shipped scenario (none sets ``use_jerk``), shortened to 0.3 s of tracking: no
    commanded sample over any limit, jerk included."""
    sc = load_scenario(default_scenario_path().parent / name)
    assert "use_jerk" not in sc.controller.model_fields_set
    sc = sc.replace(tracking={"duration": 0.3})
    log = simulate(sc)
    robot = sc.build_robot()
    assert robot.limits.j_max is not None
    counts = joint_limit_violations(log.q_cmd, log.v_cmd, robot.limits, log.dt)
    assert counts == {k: 0 for k in counts}, counts
