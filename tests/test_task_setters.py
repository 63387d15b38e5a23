"""Persistent tasks: ``set_target`` and the feed-forward setters change a task in place.

The reference for a moving target is the value-semantics loop: new tasks built every cycle from
the same target. Both loops hand the controller the same numbers (the setter checks and
re-orthonormalises a pose exactly as the constructor does), so on each path (the compiled
cascade and the numpy one) the commands must be bitwise equal, cycle by cycle, for the whole
closed loop. A stale target (a path keeping the rows of the task object it saw first) would
drift from the reference within a few cycles, since the target moves every cycle.
"""

from __future__ import annotations

import copy
import pickle
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import qpik
from qpik import ControllerConfig, QPController, hotpath
from qpik.errors import InvalidInputError
from qpik.tasks import OrientationTask, PoseTask, PositionTask, PostureTask
from qpik.testing import general_path

DT = 1e-3  # [s]
RADIUS = 0.05  # [m]
OMEGA = 2 * np.pi * 0.5  # [rad/s]
STEPS = 300
POSTURE_WEIGHT = 1e-2  # [1/(rad/s)²]: in one weighted level the pose dominates


def _controller(robot: Any, compiled: bool, monkeypatch: pytest.MonkeyPatch) -> QPController:
    cfg = ControllerConfig.from_dict({"solver": "daqp", "dt": DT})
    with general_path(not compiled):
        return QPController(robot, cfg)


def _circle(center: np.ndarray, rot0: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Target pose (4, 4) and twist (6,) of cycle ``k``: a circle in x-y, turning about z."""
    t = k * DT
    c, s = np.cos(OMEGA * t), np.sin(OMEGA * t)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec([0.0, 0.0, 0.05 * s]).as_matrix() @ rot0
    T[:3, 3] = center + RADIUS * np.array([c - 1.0, s, 0.0])
    twist = np.array([-RADIUS * OMEGA * s, RADIUS * OMEGA * c, 0.0, 0.0, 0.0, 0.05 * OMEGA * c])
    return T, twist


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
@pytest.mark.parametrize("strict", [False, True], ids=["weighted", "strict"])
@pytest.mark.parametrize("arm", ["example_arm7", "panda"])
def test_set_target_gives_the_commands_of_new_tasks_each_cycle(
    arm: str, strict: bool, compiled: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    if compiled and not hotpath.HAVE_NUMBA:
        pytest.skip("the compiled cascade needs numba (qpik[fast])")
    robot = getattr(qpik.robots, arm)()
    persistent_ctrl = _controller(robot, compiled, monkeypatch)
    fresh_ctrl = _controller(robot, compiled, monkeypatch)
    q0 = np.clip(np.full(robot.n, 0.3), robot.limits.q_min + 0.1, robot.limits.q_max - 0.1)
    T0 = robot.pose(q0)
    center, rot0 = T0[:3, 3].copy(), T0[:3, :3].copy()
    pose = PoseTask(T0, gain=10.0, feedforward=np.zeros(6))
    posture = PostureTask(q0, gain=1.0, weight=POSTURE_WEIGHT)

    def arrange(p: Any, r: Any) -> Any:
        return [[p], [r]] if strict else [p, r]

    persistent = arrange(pose, posture)
    q_a, v_a, q_b, v_b = q0.copy(), np.zeros(robot.n), q0.copy(), np.zeros(robot.n)
    for k in range(STEPS):
        T, twist = _circle(center, rot0, k)
        q_ref = q0 + 0.01 * np.sin(OMEGA * k * DT)
        pose.set_target(T)
        pose.set_feedforward(twist)
        posture.set_target(q_ref)
        a = persistent_ctrl.step(q_a, v_a, tasks=persistent)
        fresh = arrange(
            PoseTask(T, gain=10.0, feedforward=twist),
            PostureTask(q_ref, gain=1.0, weight=POSTURE_WEIGHT),
        )
        b = fresh_ctrl.step(q_b, v_b, tasks=fresh)
        assert np.array_equal(a.v, b.v), k
        assert a.status is b.status and a.scale == b.scale
        v_a, q_a = a.v, q_a + a.v * DT
        v_b, q_b = b.v, q_b + b.v * DT
    # the loop followed the moving target (a stale target would hold the tip at the start)
    tip, goal = robot.position(q_a), T[:3, 3]
    assert np.linalg.norm(tip - goal) < 0.7 * np.linalg.norm(center - goal)


def _pose(rotvec: Any, p: Any) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = p
    return T


def test_set_target_equals_the_constructor() -> None:
    """A target set later is the one a new task takes, to the bit (the same check and the same
    re-orthonormalisation), for exact and for slightly perturbed rotations."""
    rng = np.random.default_rng(7)
    task = PoseTask(np.eye(4))
    for scale in (0.0, 1e-13, 1e-8):  # exact, within 1e-12 of orthonormal, beyond it
        T = _pose(rng.normal(size=3), rng.normal(size=3))
        T[:3, :3] += scale * rng.normal(size=(3, 3))
        task.set_target(T)
        assert np.array_equal(task.target, PoseTask(T).target)
        R = T[:3, :3].copy()
        o = OrientationTask(np.eye(3))
        o.set_target(R)
        assert np.array_equal(o.target, OrientationTask(R).target)
    p = PositionTask([0.0, 0.0, 0.0])
    for x in (np.array([0.1, -0.2, 0.3]), [0.4, 0.5, -0.6], np.array([1, 2, 3])):
        p.set_target(x)
        assert np.array_equal(p.target, PositionTask(x).target)
    fortran = np.asfortranarray(T)
    task.set_target(fortran)
    assert np.array_equal(task.target, PoseTask(T).target)


@pytest.mark.parametrize(
    "bad",
    [
        np.full((4, 4), np.nan),
        np.eye(4)[:3],
        np.eye(4) + 0j,
        np.eye(4, dtype=bool),
        [["1", "0", "0", "0"]] * 4,
        np.diag([2.0, 1.0, 1.0, 1.0]),  # not a rotation
        np.eye(4) + np.eye(4, k=-3),  # last row [1, 0, 0, 1]
    ],
    ids=["nan", "shape", "complex", "bool", "str", "scaled", "last row"],
)
def test_set_target_rejects_bad_poses_before_any_change(bad: Any) -> None:
    T = _pose([0.1, 0.2, 0.3], [0.4, 0.5, 0.6])
    task = PoseTask(T)
    before = task.target.copy()
    with pytest.raises(InvalidInputError, match=r"^PoseTask\.target") as info:
        task.set_target(bad)
    assert "\n" not in str(info.value).split(":")[0]
    assert np.array_equal(task.target, before)


@pytest.mark.parametrize(
    ("make", "bad"),
    [
        (lambda: PositionTask([0.0, 0.0, 0.0]), [1.0, np.inf, 0.0]),
        (lambda: PositionTask([0.0, 0.0, 0.0]), np.array([np.nan, 0.0, 0.0])),
        (lambda: PositionTask([0.0, 0.0, 0.0]), np.array([1e3, 0.0, 0.0])),  # beyond 100 m
        (lambda: PositionTask([0.0, 0.0, 0.0]), [1.0, 2.0]),
        (lambda: PositionTask([0.0, 0.0, 0.0]), np.array([1, 2, 3]) + 1j),
        (lambda: PostureTask(np.zeros(4)), np.zeros(5)),
        (lambda: PostureTask(np.zeros(4)), [True, False, True, False]),
        (lambda: OrientationTask(np.eye(3)), np.eye(3) * 2.0),
    ],
)
def test_vector_setters_reject_bad_targets(make: Any, bad: Any) -> None:
    task = make()
    before = task.target.copy()
    with pytest.raises(InvalidInputError, match=rf"^{type(task).__name__}\.target"):
        task.set_target(bad)
    assert np.array_equal(task.target, before)


def test_feedforward_setters() -> None:
    task = PositionTask([0.0, 0.0, 0.0], gain=2.0)
    robot = qpik.robots.paper_arm()
    q = np.full(robot.n, 0.4)
    base = task.compute(robot, q).velocity.copy()
    task.set_feedforward([0.1, 0.0, -0.1])
    assert np.allclose(task.compute(robot, q).velocity, base + np.array([0.1, 0.0, -0.1]))
    task.set_feedforward(None)
    assert task.feedforward is None
    assert np.array_equal(task.compute(robot, q).velocity, base)
    task.set_scalable([0.0, 1.0, 0.0])
    assert np.array_equal(task.compute(robot, q).scalable, [0.0, 1.0, 0.0])
    with pytest.raises(InvalidInputError, match=r"^PositionTask\.feedforward"):
        task.set_feedforward([0.0, np.nan, 0.0])
    with pytest.raises(InvalidInputError, match=r"^PoseTask\.scalable"):
        PoseTask(np.eye(4)).set_scalable(np.zeros(3))


def test_fields_stay_read_only_and_private() -> None:
    """The task owns its target: a caller's array is copied on set, and the field is read-only."""
    mine = np.array([0.1, 0.2, 0.3])
    task = PositionTask([0.0, 0.0, 0.0])
    task.set_target(mine)
    mine[:] = 9.0
    assert np.array_equal(task.target, [0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="read-only"):
        task.target[0] = 1.0


def test_with_target_leaves_the_task_unchanged() -> None:
    task = PostureTask(np.zeros(3), gain=2.0, weight=[1.0, 2.0, 3.0])
    other = task.with_target([0.1, 0.2, 0.3])
    assert np.array_equal(task.target, np.zeros(3))
    assert np.array_equal(other.target, [0.1, 0.2, 0.3])
    assert other.gain == 2.0 and np.array_equal(other.weight, task.weight)
    other.set_target([1.0, 1.0, 1.0])
    assert np.array_equal(task.target, np.zeros(3))


@pytest.mark.parametrize("clone", [pickle.loads, copy.deepcopy], ids=["pickle", "deepcopy"])
def test_setters_work_on_a_copied_task(clone: Any) -> None:
    task = PoseTask(np.eye(4), feedforward=np.zeros(6))
    copied = clone(pickle.dumps(task)) if clone is pickle.loads else clone(task)
    T = _pose([0.0, 0.0, 0.5], [1.0, 0.0, 0.0])
    copied.set_target(T)
    copied.set_feedforward(np.ones(6))
    assert np.array_equal(copied.target, PoseTask(T).target)
    assert np.array_equal(copied.feedforward, np.ones(6))
    assert np.array_equal(task.target, np.eye(4))


def test_set_target_does_not_allocate() -> None:
    """A float64 C-contiguous target is checked and written into the task's own array: the
    array behind the field stays the same object, and no new memory is held after the call."""
    import tracemalloc

    task = PoseTask(np.eye(4))
    T = _pose([0.1, 0.0, 0.0], [0.3, 0.0, 0.2])
    task.set_target(T)  # compile, warm up
    buffer = task.target.base
    tracemalloc.start()
    try:
        for _ in range(100):
            task.set_target(T)
        current, _peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert task.target.base is buffer
    assert current < 1024  # bytes: nothing kept per call (100 calls)
