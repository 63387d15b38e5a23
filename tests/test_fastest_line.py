"""The null-space path search of :mod:`qpik.motion.fastest`.

Independent references: toppra times the paths (not qpik's own timing), forward kinematics
checks the line, the paper arm's geometry gives the azimuth identity the lower bound of
``experiments/redundancy_time.py`` rests on, and a hand-written loop executes the move.
"""

from __future__ import annotations

import numpy as np
import pytest

from experiments.redundancy_time import azimuth_bound
from experiments.timing_vs_toppra import toppra_timing
from qpik import ControllerConfig, QPController
from qpik.motion import ColdStart, MotionPhase
from qpik.motion.fastest import faster_path, fastest_line
from qpik.motion.line import LINE_MARGIN, line_joint_path
from qpik.motion.planner import time_optimal_line
from qpik.robots import DHChain, DHRow, paper_arm
from qpik.robots.limits import JointLimits
from qpik.trajectory import segment_distance

HOME = np.full(5, 0.5)
TARGET = np.array([0.070, 0.030, 0.060])  # the default scenario's start [m]
#: a small search keeps the test short (the default is 150 candidates)
QUICK = {"basis": 2, "evaluations": 20}


@pytest.fixture(scope="module")
def searched():
    robot = paper_arm()
    line = line_joint_path(robot, HOME, TARGET)
    path, count = faster_path(robot, line, limits=robot.limits, **QUICK)
    return robot, line, path, count


def test_the_path_found_is_faster_by_toppra_and_holds_the_line(searched):
    robot, line, path, count = searched
    assert path is not line and 0 < count <= QUICK["evaluations"] + 2
    before = toppra_timing(line.spline(), robot)[0]
    after = toppra_timing(path.spline(), robot)[0]
    assert after < 0.97 * before  # toppra, not the search's own timing, sees a faster path
    x = np.array([robot.position(q) for q in path.q_path])
    assert segment_distance(x, line.p0, line.p1).max() < 1e-6
    s = np.linalg.norm(x - line.p0, axis=1)  # the points keep their places along the line
    np.testing.assert_allclose(s, np.linspace(0.0, line.length, s.size), atol=1e-6)
    lim = robot.limits
    assert np.all(path.q_path[1:] >= lim.q_min + LINE_MARGIN - 1e-12)
    assert np.all(path.q_path[1:] <= lim.q_max - LINE_MARGIN + 1e-12)
    np.testing.assert_array_equal(path.q_path[0], HOME)


def test_the_base_joint_follows_the_azimuth_so_the_bound_holds(searched):
    """The paper arm's joints 2-5 are parallel and perpendicular to joint 1: the end effector's
    azimuth is ``q_1`` on any path of the line, so joint 1's own optimal time bounds all."""
    robot, line, path, _ = searched
    for q_path in (line.q_path, path.q_path):
        x = np.array([robot.position(q) for q in q_path])
        np.testing.assert_allclose(q_path[:, 0], np.arctan2(x[:, 1], x[:, 0]), atol=1e-6)
    bound = azimuth_bound(robot, HOME, line.p0, line.p1)
    assert bound <= toppra_timing(path.spline(), robot)[0] + 1e-3
    assert bound <= toppra_timing(line.spline(), robot)[0] + 1e-3


def test_the_planner_is_never_slower_than_the_default():
    robot = paper_arm()
    kw = dict(limits=robot.limits, speed_fraction=1.0, min_duration=1e-3)
    default = time_optimal_line(robot, HOME, TARGET, **kw)
    fast = fastest_line.configured(**QUICK)(robot, HOME, TARGET, **kw)
    assert fast.feasible and fast.duration < default.duration
    assert fast.facts["path_search"] == "null space"


def test_an_arm_without_redundancy_keeps_the_continuation():
    rows = [DHRow(0.0, 0.0, np.pi / 2), DHRow(0.0, 0.2, 0.0), DHRow(0.0, 0.2, 0.0)]
    arm = DHChain(rows, JointLimits.create(3, -np.pi, np.pi, 1.0, 10.0, 1000.0))
    q0 = np.array([0.2, 0.6, -0.9])
    line = line_joint_path(arm, q0, arm.position(q0) + np.array([0.02, 0.01, 0.0]))
    path, count = faster_path(arm, line, limits=arm.limits)
    assert path is line and count == 0


def test_the_cold_start_executes_the_faster_plan_within_the_limits():
    robot = paper_arm()
    dt = 1e-3
    ctrl = QPController(robot, ControllerConfig(dt=dt, scale_weight=0.01))
    planner = fastest_line.configured(**QUICK)
    motion = ColdStart(ctrl, TARGET, nullspace_gain=300.0, q=HOME, planner=planner)
    q, v, a = HOME.copy(), np.zeros(5), np.zeros(5)
    qs, vs = [q.copy()], []
    for _ in range(3000):
        out = motion.step(q, v, a_prev=a)
        if out.phase is not MotionPhase.COLD_START:
            break
        a, v = (out.v - v) / dt, out.v
        q = q + v * dt
        qs.append(q.copy())
        vs.append(v.copy())
    else:
        pytest.fail("the move did not hand over")
    assert motion.info()["path_search"] == "null space"
    assert np.linalg.norm(robot.position(q) - TARGET) < 1e-4
    x = np.array([robot.position(qk) for qk in qs])
    assert segment_distance(x, x[0], TARGET).max() < 1e-5
    lim, v_arr = robot.limits, np.array(vs)
    acc = np.diff(np.vstack([np.zeros((1, 5)), v_arr]), axis=0) / dt
    assert np.all(np.abs(v_arr) <= lim.v_max * (1 + 1e-9))
    assert np.all(np.abs(acc) <= lim.a_max * (1 + 1e-9))
    default = time_optimal_line(
        robot, HOME, TARGET, limits=lim, speed_fraction=1.0, min_duration=dt
    )
    assert len(vs) * dt < default.duration  # the executed move is the shorter one
