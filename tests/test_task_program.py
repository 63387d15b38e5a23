"""The tasks form in one kernel call (qpik.engine.tasks) against the general (numpy) path.

Both paths compute every task's rows with the same formulas in the same order (the task
kernels of qpik.compiled.rotation_kernels, the tip kinematics kernel, ``W^{1/2} J`` row by row),
the box with the same kernel, and the cascade with the same stage kernels; they differ only in
how a QP is solved: daqp's C routines against ``daqp.Model``, each point polished onto its
active set by the same kernel. As in tests/test_tasks_compiled.py the commands then agree to
the rounding of the KKT solves, cond(P) ≤ 1e6 · 1e-16 · 10 rad/s = 1e-9 rad/s (:data:`TOL`),
and the level reports (rows of norm ~1) to ``√n`` times that.

The rows agree to the last bit (a full weight's root is applied by the same kernel on both
paths, ``qpik.compiled.tasks_kernels.root_times``), so no decision of the cascade (the centre
check of a lower stage, the keep rule) can go differently on rounding.

A step where either path falls back (a stage daqp does not solve; the two daqp workspaces have
different warm starts) is compared only for what every step guarantees: a finite command inside
the box.
"""

from __future__ import annotations

import copy
import pickle
from typing import Any

import numpy as np
import pytest
from conftest import assert_meet_relaxed_rows, panda_urdf

import qpik
from qpik import ControllerConfig, InvalidInputError, QPController, StepStatus, hotpath
from qpik.robots import TreeChain, example_arm7, from_urdf, panda
from qpik.tasks import (
    DampingTask,
    ManipulabilityTask,
    OrientationTask,
    PoseTask,
    PositionTask,
    PostureTask,
    TaskRows,
)
from qpik.testing import general_path

pytestmark = pytest.mark.skipif(not hotpath.HAVE_NUMBA, reason="task programs need numba")

TOL = 1e-9  # [rad/s] (module doc)
DT = 1e-3  # [s]
STEPS = 300


def _pair(robot: Any, cfg: ControllerConfig) -> tuple[QPController, QPController]:
    compiled = QPController(robot, cfg)
    with general_path():
        general = QPController(robot, cfg)
    assert general.tasks_engine == "numpy"
    return compiled, general


def _home(robot: Any) -> np.ndarray:
    lim = robot.limits
    return np.clip(np.full(robot.n, 0.3), lim.q_min + 0.1, lim.q_max - 0.1)


def _same(got: Any, ref: Any) -> None:
    np.testing.assert_allclose(got.v, ref.v, rtol=0, atol=TOL)
    assert got.status is ref.status, (got.status, ref.status, ref.message)
    assert got.message == ref.message
    assert (ref.message == "") is (ref.status not in (StepStatus.RELAXED, StepStatus.FALLBACK))
    assert got.relaxation == pytest.approx(ref.relaxation, rel=1e-9, abs=1e-12)
    assert got.scale == pytest.approx(ref.scale, abs=TOL)
    assert got.levels_solved == ref.levels_solved
    assert got.unreachable == ref.unreachable
    np.testing.assert_allclose(got.x, ref.x, rtol=0, atol=1e-13)
    assert got.w == pytest.approx(ref.w, abs=1e-13)
    np.testing.assert_array_equal(got.active, ref.active)
    for name in ("lo", "hi", "lo_source", "hi_source", "jerk_relaxed"):  # one box formula
        np.testing.assert_array_equal(getattr(got.box, name), getattr(ref.box, name))
    assert len(got.levels) == len(ref.levels)
    for a, b in zip(got.levels, ref.levels, strict=True):
        np.testing.assert_allclose(a.achieved, b.achieved, rtol=0, atol=10 * TOL)
        np.testing.assert_allclose(a.commanded, b.commanded, rtol=0, atol=10 * TOL)
        assert a.residual == pytest.approx(b.residual, abs=10 * TOL)


def _tasks(robot: Any, case: str) -> tuple[list[Any], dict[str, Any]]:
    q0 = _home(robot)
    n = robot.n
    T = robot.pose(q0)
    t = {
        "pose": PoseTask(T, gain=10.0),
        "pose_w": PoseTask(
            T,
            gain=5.0,
            position_weight=np.array([[2.0, 0.5, 0.0], [0.5, 1.0, 0.0], [0, 0, 1.0]]),
            orientation_weight=[1.0, 2.0, 3.0],
        ),
        "position": PositionTask(T[:3, 3], gain=8.0, weight=[1.0, 2.0, 3.0]),
        "orientation": OrientationTask(T[:3, :3], gain=3.0),
        "posture": PostureTask(q0, gain=1.0),
        "posture_w": PostureTask(q0, gain=2.0, weight=np.diag(np.arange(1.0, n + 1)) + 0.1),
        "damping": DampingTask(1e-2),
        "manip": ManipulabilityTask(0.5),
    }
    levels = {
        "weighted pose + posture": [t["pose"], t["posture"]],
        "strict pose > posture": [[t["pose"]], [t["posture"]]],
        "strict pose > posture + manipulability": [[t["pose"]], [t["posture"], t["manip"]]],
        "weighted position + orientation + damping + manipulability": [
            t["position"],
            t["orientation"],
            t["damping"],
            t["manip"],
        ],
        "weighted, full weights": [t["pose_w"], t["posture_w"]],
        "strict pose > manipulability": [[t["pose"]], [t["manip"]]],
        "strict position > posture, full weight": [[t["position"]], [t["posture_w"]]],
    }
    return levels[case], t


CASES = [
    "weighted pose + posture",
    "strict pose > posture",
    "strict pose > posture + manipulability",
    "weighted position + orientation + damping + manipulability",
    "weighted, full weights",
    "strict pose > manipulability",
    "strict position > posture, full weight",
]


def _robots() -> dict[str, Any]:
    return {"panda DH": panda(), "example_arm7 URDF": example_arm7()}


@pytest.mark.parametrize("jerk", [False, True], ids=["no a_prev", "a_prev (jerk)"])
@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("robot_name", ["panda DH", "example_arm7 URDF"])
def test_the_program_gives_the_general_paths_step(robot_name: str, case: str, jerk: bool) -> None:
    """A closed loop with the targets moving every cycle through the setters, feed-forwards
    and scalable parts switched on and off, the posture reference moved: every step the general
    path's (module doc), the program answering every step both paths solve."""
    robot = _robots()[robot_name]
    compiled, general = _pair(robot, ControllerConfig(solver="daqp", dt=DT))
    tasks, t = _tasks(robot, case)
    rng = np.random.default_rng(41)
    q0 = _home(robot)
    T0 = robot.pose(q0)
    q, v, a = q0.copy(), np.zeros(robot.n), np.zeros(robot.n)
    fell = 0
    for k in range(STEPS):
        T = T0.copy()
        T[:3, 3] += 0.1 * np.array([np.sin(k / 50), np.cos(k / 70) - 1.0, 0.2 * np.sin(k / 30)])
        t["pose"].set_target(T)
        t["pose_w"].set_target(T)
        t["position"].set_target(T[:3, 3])
        if k % 3 == 0:
            t["pose"].set_feedforward(rng.normal(size=6) * 0.1)
        if k % 7 == 0:
            t["pose"].set_feedforward(None)
        if k % 5 == 0:
            t["position"].set_scalable(rng.normal(size=3) * 0.3)
            t["pose"].set_scalable(rng.normal(size=6) * 0.2)
        if k % 11 == 0:
            t["position"].set_scalable(None)
            t["pose"].set_scalable(None)
        if k % 13 == 0:
            t["posture"].set_target(q0 + rng.normal(size=robot.n) * 0.1)
        before = compiled.compiled_steps
        got = compiled.step(q, v, tasks=tasks, a_prev=a if jerk else None)
        ref = general.step(q, v, tasks=tasks, a_prev=a if jerk else None)
        assert got.box.contains(got.v) and np.all(np.isfinite(got.v))
        if StepStatus.FALLBACK in (got.status, ref.status):
            fell += 1
        else:
            assert compiled.compiled_steps == before + 1
            _same(got, ref)
        a = (got.v - v) / DT
        v = got.v
        q = q + v * DT
    assert fell <= STEPS // 20


def test_a_new_list_of_the_same_tasks_and_a_changed_list() -> None:
    """The program is found for a list made anew each cycle; a task appended to the kept list,
    or the list of another controller's tasks, gives that list's step (not a stale program)."""
    robot = panda()
    compiled, general = _pair(robot, ControllerConfig(dt=DT))
    q = _home(robot)
    v = np.zeros(robot.n)
    pose, posture = PoseTask(robot.pose(q + 0.05), gain=5.0), PostureTask(q, gain=1.0)
    for _ in range(3):
        _same(compiled.step(q, v, tasks=[pose, posture]), general.step(q, v, tasks=[pose, posture]))
    assert compiled.compiled_steps == 3
    kept = [[pose], [posture]]
    _same(compiled.step(q, v, tasks=kept), general.step(q, v, tasks=kept))
    kept[1].append(ManipulabilityTask(2.0))
    _same(compiled.step(q, v, tasks=kept), general.step(q, v, tasks=kept))
    kept[0][0] = PoseTask(robot.pose(q - 0.05), gain=5.0)
    _same(compiled.step(q, v, tasks=kept), general.step(q, v, tasks=kept))
    assert compiled.compiled_steps == 6
    for k in range(12):  # more lists than a controller keeps programs for: each still right
        tasks = [PoseTask(robot.pose(q + 0.01 * k), gain=5.0), posture]
        _same(compiled.step(q, v, tasks=tasks), general.step(q, v, tasks=tasks))
    assert compiled.compiled_steps == 18


def test_value_semantics_and_copies_keep_the_live_values() -> None:
    """``with_target``, ``dataclasses.replace`` (new tasks), a deep copy and a pickle round trip
    of a task whose setters were used: each task's step is the general path's for its own
    values."""
    robot = example_arm7()
    compiled, general = _pair(robot, ControllerConfig(dt=DT, priority="strict"))
    q = _home(robot)
    v = np.zeros(robot.n)
    pose = PoseTask(robot.pose(q), gain=5.0)
    target = robot.pose(q + 0.1)
    pose.set_target(target)
    pose.set_feedforward([0.01, 0.0, 0.02, 0.0, 0.1, 0.0])
    others = [pose.with_target(robot.pose(q - 0.1)), copy.deepcopy(pose)]
    others.append(pickle.loads(pickle.dumps(pose)))
    others[1].set_target(robot.pose(q + 0.2))
    for task in (pose, *others):
        tasks = [[task], [PostureTask(q)]]
        _same(compiled.step(q, v, tasks=tasks), general.step(q, v, tasks=tasks))
    assert compiled.compiled_steps == 4
    np.testing.assert_allclose(pose.target, target, rtol=0, atol=1e-12)  # the copies: not into it


class _OwnCompute(PoseTask):
    """A subclass with its own rows: half the pose task's velocity."""

    calls = 0

    def compute(self, robot: Any, q: np.ndarray) -> TaskRows:
        type(self).calls += 1
        rows = super().compute(robot, q)
        return TaskRows(rows.jacobian, 0.5 * rows.velocity, rows.weight)


class _UserTask:
    """A duck-typed user task: the first joint toward 0."""

    def compute(self, robot: Any, q: np.ndarray) -> TaskRows:
        jac = np.zeros((1, robot.n))
        jac[0, 0] = 1.0
        return TaskRows(jac, np.array([-q[0]]), np.ones(1))


def test_user_tasks_and_subclasses_run_their_own_compute() -> None:
    """A list with a user's task or a subclass with its own ``compute`` takes the general path
    (its ``compute`` runs every step, its rows are used), beside built-in tasks."""
    robot = panda()
    compiled, general = _pair(robot, ControllerConfig(dt=DT))
    q = _home(robot)
    v = np.zeros(robot.n)
    own = _OwnCompute(robot.pose(q + 0.05), gain=5.0)
    for tasks in ([own, PostureTask(q)], [PoseTask(robot.pose(q)), _UserTask()]):
        for _ in range(2):
            got, ref = compiled.step(q, v, tasks=tasks), general.step(q, v, tasks=tasks)
            np.testing.assert_allclose(got.v, ref.v, rtol=0, atol=TOL)
    assert _OwnCompute.calls == 4  # both controllers, both steps
    plain = PoseTask(robot.pose(q + 0.05), gain=5.0)
    assert np.abs(compiled.step(q, v, tasks=[plain, PostureTask(q)]).v - got.v).max() > 1e-6


def test_new_limits_damping_and_lambda_zero() -> None:
    """Limits replaced on the controller, a per-step damping and ``damping = 0`` (one weighted
    level solved strictly, the general path's rule): each the general path's step."""
    robot = panda()
    cfg = ControllerConfig(dt=DT)
    compiled, general = _pair(robot, cfg)
    q = _home(robot)
    v = np.zeros(robot.n)
    tasks = [PoseTask(robot.pose(q + 0.2), gain=20.0), PostureTask(q)]
    _same(compiled.step(q, v, tasks=tasks), general.step(q, v, tasks=tasks))
    slow = robot.limits.with_overrides(v_max=0.2 * robot.limits.v_max)
    compiled.limits = general.limits = slow
    got, ref = compiled.step(q, v, tasks=tasks), general.step(q, v, tasks=tasks)
    _same(got, ref)
    assert np.all(got.box.hi <= 0.2 * robot.limits.v_max + 1e-15)
    for damping in (1e-3, 0.5, 0.0):
        got = compiled.step(q, v, tasks=tasks, damping=damping)
        _same(got, general.step(q, v, tasks=tasks, damping=damping))
    assert compiled.compiled_steps == 5  # λ = 0 too, by the compiled cascade (one strict level)


def test_bad_input_raises_as_on_the_general_path() -> None:
    """NaN or a wrong length in ``q``, ``v_prev`` or ``a_prev``, and a scalable part below the
    first level: the general path's error, raised by the same call, no state changed."""
    robot = panda()
    ctrl = QPController(robot, ControllerConfig(dt=DT))
    q = _home(robot)
    v = np.zeros(robot.n)
    pose, posture = PoseTask(robot.pose(q), gain=5.0), PostureTask(q)
    ctrl.step(q, v, tasks=[[pose], [posture]])
    bad_q = q.copy()
    bad_q[2] = np.nan
    for kwargs in (
        {"q": bad_q, "v_prev": v},
        {"q": q[:-1], "v_prev": v},
        {"q": q, "v_prev": np.full(robot.n, np.inf)},
        {"q": q, "v_prev": v, "a_prev": np.zeros(3)},
    ):
        with pytest.raises(InvalidInputError):
            ctrl.step(tasks=[[pose], [posture]], **kwargs)
    low = PositionTask(robot.position(q), scalable=[0.1, 0.0, 0.0])
    with pytest.raises(InvalidInputError, match="first level"):
        ctrl.step(q, v, tasks=[[pose], [low]])
    before = ctrl.compiled_steps
    res = ctrl.step(q, v, tasks=[[pose], [posture]])  # the program still answers
    assert ctrl.compiled_steps == before + 1 and res.status is not StepStatus.FALLBACK


def test_a_daqp_failure_falls_back_and_says_so() -> None:
    """daqp limited to two iterations cannot solve a step that needs several: the program does
    not answer, the general path falls back and reports it, the command stays in the box."""
    robot = panda()
    cfg = ControllerConfig(dt=DT, solver_options={"iter_limit": 2})  # 1: rejected by the config
    ctrl = QPController(robot, cfg)
    q = _home(robot)
    v = np.zeros(robot.n)
    tasks = [PoseTask(robot.pose(q + 0.3), gain=50.0), PostureTask(q - 0.3, gain=10.0)]
    res = ctrl.step(q, v, tasks=tasks)
    assert res.status is StepStatus.FALLBACK and res.message
    assert res.box.contains(res.v) and ctrl.compiled_steps == 0


def test_the_panda_urdf_tree() -> None:
    """The Panda of example-robot-data (a URDF tree chain): the program's steps are the general
    path's."""
    robot = from_urdf(panda_urdf(), "panda_hand", a_max=10.0)
    assert isinstance(robot, TreeChain)
    compiled, general = _pair(robot, ControllerConfig(dt=DT, priority="strict"))
    q = _home(robot)
    v = np.zeros(robot.n)
    pose, posture = PoseTask(robot.pose(q), gain=10.0), PostureTask(q)
    T0 = robot.pose(q)
    for k in range(100):
        T = T0.copy()
        T[:3, 3] += 0.05 * np.array([np.cos(k / 20) - 1.0, np.sin(k / 20), 0.0])
        pose.set_target(T)
        got = compiled.step(q, v, tasks=[[pose], [posture]])
        _same(got, general.step(q, v, tasks=[[pose], [posture]]))
        v = got.v
        q = q + v * DT
    assert compiled.compiled_steps == 100


def test_readme_loop_runs_on_the_program() -> None:
    """The README's moving-target loop (persistent tasks, ``set_target``, ``set_feedforward``):
    every step answered by the program and inside its box."""
    robot = qpik.robots.example_arm7()
    ctrl = QPController(robot, ControllerConfig.from_dict({"solver": "daqp", "dt": 1e-3}))
    q, v = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.9, 0.0]), np.zeros(7)
    target = robot.pose(q)
    center, r, w = target[:3, 3].copy(), 0.05, np.pi
    pose, posture = PoseTask(target, gain=10.0), PostureTask(q, gain=1.0)
    levels = [[pose], [posture]]
    for k in range(200):
        c, s = np.cos(w * k * 1e-3), np.sin(w * k * 1e-3)
        target[:3, 3] = center + r * np.array([c - 1.0, s, 0.0])
        pose.set_target(target)
        pose.set_feedforward([-r * w * s, r * w * c, 0.0, 0.0, 0.0, 0.0])
        res = ctrl.step(q, v, tasks=levels)
        assert res.box.contains(res.v)
        v, q = res.v, q + res.v * 1e-3
    assert ctrl.compiled_steps == 200
    assert np.linalg.norm(robot.position(q) - target[:3, 3]) < 1e-3  # on the circle


def test_new_signatures_every_cycle_stop_making_programs() -> None:
    """A list whose gain changes every cycle has a new signature each time: the first
    ``MAX_BUILDS`` get programs, the rest the general path; every step is the general path's."""
    from qpik.engine.tasks import MAX_BUILDS, TasksStepResult

    robot = panda()
    compiled, general = _pair(robot, ControllerConfig(dt=DT))
    q = _home(robot)
    v = np.zeros(robot.n)
    posture = PostureTask(q)
    programs = 0
    for k in range(MAX_BUILDS + 6):
        tasks = [PoseTask(robot.pose(q + 0.05), gain=1.0 + k), posture]
        got = compiled.step(q, v, tasks=tasks)
        programs += isinstance(got, TasksStepResult)
        _same(got, general.step(q, v, tasks=tasks))
    assert programs == MAX_BUILDS  # the others: the general path's compiled cascade


def test_the_readme_collision_loop_with_a_program() -> None:
    """The README's collision loop (pose > posture behind a pole, above a table): the
    collision limit's rows go into the program, and every step is the general path's (which
    computes the same rows, ``CollisionLimit.compute_with_velocity``) and answered by the
    program, a step whose rows the box cannot meet too: the program relaxes them as the general
    path does (``RELAXED``, the same relaxation and message) and runs its kernel again."""
    from qpik import limits as qlimits
    from qpik.collision import Capsule, Obstacle, Plane, RobotGeometry, translation
    from qpik.engine.tasks import TasksStepResult

    arm = example_arm7()
    q, v = np.array([0.8, 0.7, 0.0, -1.2, 0.0, 0.9, 0.0]), np.zeros(7)
    target = translation(*([0.45, -0.35, 0.35] - arm.position(q))) @ arm.pose(q)
    table = Obstacle(Plane(), translation(0.0, 0.0, 0.05))
    pole = Obstacle(Capsule(0.04, 0.8), translation(0.3, -0.1, 0.45))
    geom = RobotGeometry.capsule_chain(arm, 0.05)
    limit = qlimits.CollisionLimit(geom, [table, pole], rng=np.random.default_rng(0))
    compiled, general = _pair(arm, ControllerConfig(dt=DT))
    levels = [[PoseTask(target, gain=4.0)], [PostureTask(q.copy())]]
    programs = 0
    for _ in range(1500):
        got = compiled.step(q, v, tasks=levels, limits=[limit])
        ref = general.step(q, v, tasks=levels, limits=[limit])
        assert got.box.contains(got.v)
        assert ref.status is not StepStatus.FALLBACK, ref.message
        programs += isinstance(got, TasksStepResult)
        _same(got, ref)
        v = got.v
        q = q + v * DT
    assert programs == 1500
    assert limit.min_distance(q) >= limit.d_min - 1e-4


def test_a_relaxed_step_is_the_programs() -> None:
    """An obstacle pushed into the arm faster than the box lets it give way: the rows cannot
    be met, and the program relaxes them as the general path does (the same command, status
    ``RELAXED``, relaxation and message). Where daqp calls the relaxed QP empty all the same,
    the program's step is the general path's fallback, the relaxed rows' point (``FALLBACK``,
    the same command, message and level reports), but on the few steps where one path's daqp
    solves the relaxed QP and the other's calls it empty (both answers then meet the relaxed
    rows). Every command is finite and in its box."""
    from qpik import limits as qlimits
    from qpik.collision import Obstacle, RobotGeometry, Sphere, translation
    from qpik.engine.tasks import TasksStepResult

    arm = example_arm7()
    q, v = np.array([0.8, 0.7, 0.0, -1.2, 0.0, 0.9, 0.0]), np.zeros(7)
    geom = RobotGeometry.capsule_chain(arm, 0.05)
    tip = arm.position(q)
    start = tip + np.array([0.0, 0.0, 0.12])
    ball = Obstacle(Sphere(0.03), translation(*start))
    limit = qlimits.CollisionLimit(geom, [ball], self_collision=False)
    compiled, general = _pair(arm, ControllerConfig(dt=DT))
    levels = [[PoseTask(arm.pose(q), gain=4.0)], [PostureTask(q.copy())]]
    seen = {StepStatus.RELAXED: 0, StepStatus.FALLBACK: 0}
    diverged = 0
    for k in range(300):  # the ball falls onto the tool at 1 m/s: the box cannot dodge it
        ball.move(translation(*(start - np.array([0.0, 0.0, 1.0 * k * DT]))), dt=DT)
        got = compiled.step(q, v, tasks=levels, limits=[limit])
        ref = general.step(q, v, tasks=levels, limits=[limit])
        assert got.box.contains(got.v) and np.all(np.isfinite(got.v))
        assert isinstance(got, TasksStepResult)
        if StepStatus.FALLBACK in (got.status, ref.status) and got.status is not ref.status:
            # the same relaxed QP solved by one daqp workspace, called empty by the other
            assert_meet_relaxed_rows(limit.compute_with_velocity(arm, q, v, DT), [got, ref])
            diverged += 1
            v = got.v
            q = q + v * DT
            continue
        _same(got, ref)
        if got.status in seen:
            seen[got.status] += 1
            assert got.relaxation > 0.0 and "relaxed by up to" in got.message
        v = got.v
        q = q + v * DT
    assert seen[StepStatus.RELAXED] > 20, seen
    assert diverged <= 3, diverged  # the two paths agree on every other step


def test_linear_limit_rows_in_the_program() -> None:
    """``LinearLimit`` rows, alone and after a collision limit's, go into the program: on a
    closed loop whose rows cap two joint-velocity combinations below what the pose task asks
    (so that they bind), every step is answered by the program and equals the general path's;
    the rows hold on every command. Rows that no command in the box can meet (hard: not
    relaxable) leave the step to the general path, which falls back as always."""
    from qpik import limits as qlimits
    from qpik.collision import Obstacle, RobotGeometry, Sphere, translation
    from qpik.engine.tasks import TasksStepResult

    arm = example_arm7()
    q0 = np.array([0.8, 0.7, 0.0, -1.2, 0.0, 0.9, 0.0])
    G = np.zeros((2, 7))
    G[0, 0], G[0, 1], G[1, 3] = 1.0, 1.0, -1.0
    rows = qlimits.LinearLimit(G, [0.05, 0.08])
    geom = RobotGeometry.capsule_chain(arm, 0.05)
    ball = Obstacle(Sphere(0.03), translation(*(arm.position(q0) + np.array([0.0, 0.3, 0.0]))))
    near = qlimits.CollisionLimit(geom, [ball], self_collision=False)
    target = translation(-0.2, 0.1, -0.15) @ arm.pose(q0)
    for limits in ([rows], [near, rows]):
        compiled, general = _pair(arm, ControllerConfig(dt=DT))
        levels = [[PoseTask(target, gain=4.0)], [PostureTask(q0.copy())]]
        q, v = q0.copy(), np.zeros(7)
        bound = 0
        for _ in range(400):
            got = compiled.step(q, v, tasks=levels, limits=limits)
            ref = general.step(q, v, tasks=levels, limits=limits)
            assert isinstance(got, TasksStepResult)
            _same(got, ref)
            assert np.all(G @ got.v <= rows.h + 1e-9)
            bound += bool(np.any(G @ got.v > rows.h - 1e-6))
            v = got.v
            q = q + v * DT
        assert bound > 100  # the rows shaped the motion
    compiled, general = _pair(arm, ControllerConfig(dt=DT))
    wall = [qlimits.LinearLimit(np.ones((1, 7)), [-100.0])]  # Σ v ≤ −100 rad/s: not in the box
    levels = [[PoseTask(target, gain=4.0)], [PostureTask(q0.copy())]]
    got = compiled.step(q0, np.zeros(7), tasks=levels, limits=wall)
    ref = general.step(q0, np.zeros(7), tasks=levels, limits=wall)
    assert not isinstance(got, TasksStepResult) and got.status is StepStatus.FALLBACK
    np.testing.assert_array_equal(got.v, ref.v)
    assert got.box.contains(got.v)
