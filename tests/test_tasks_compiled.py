"""The tasks form's compiled cascade (qpik.engine.levels) against the general one
(qpik.hierarchy.Cascade), on closed loops with bounds active.

Tolerances. Both paths build every QP with the same kernels (qpik.compiled.qp_kernels,
qpik.compiled.strict_kernels) from the same task rows, box and limit rows, so they differ only
in how a QP is solved:

* daqp's C routines (compiled) against ``daqp.Model`` (general), each point then polished by
  the same kernel on the same QP (the lower stages' padding to ``n`` variables is left out of
  the polish): the polished point is the KKT point of the active set both find, so the
  commands agree to the rounding of the KKT solves, with cond(P) ≤ 1e6 (stage 1,
  ``ε = 1e-6`` against rows of norm ~1) 1e6 · 1e-16 · 10 rad/s = 1e-9 rad/s
  (:data:`DIRECT_TOL`);
* another solver (proxqp, osqp): the compiled path hands it the QP of ``qpik.qp.level_qp``
  itself, so both paths polish answers of the same QP onto the same active set; a warm start
  that differs can move the solver's own point within its tolerance but not the polished one
  beyond rounding, checked here to the polish's accuracy ``POLISHED_ACCURACY`` (1e-8 rad/s).

The task rows are ~1 (Jacobian entries up to the reach, 1 m; posture and damping rows the
identity), so the level reports (``A v``) agree to ``√n`` times the command's tolerance. A lower
level moves the levels above by at most ``√d · TASK_TOL`` (``qpik.qp.keep_levels``: ≤ 3e-8
here) plus the snap onto box edges (``ACTIVE_TOL`` = 1e-9 rad/s per joint): :data:`UPPER_TOL`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import qpik
from qpik import ControllerConfig, QPController, StepStatus, hotpath
from qpik.limits import Limit, LimitRows, LinearLimit
from qpik.solvers import POLISHED_ACCURACY
from qpik.tasks import DampingTask, ManipulabilityTask, PoseTask, PositionTask, PostureTask
from qpik.testing import general_path

pytestmark = pytest.mark.skipif(
    not hotpath.HAVE_NUMBA, reason="the compiled cascade needs numba (qpik[fast])"
)

DIRECT_TOL = 1e-9  # [rad/s] daqp on both paths (module doc)
UPPER_TOL = 1e-6  # [task units] a level above, moved by the ones below (module doc)
DT = 1e-2  # [s]: at 1 ms the acceleration box presses v̄ into a vertex on nearly every step
HOLD = 50  # steps a target is held
STEPS = 150
GAIN = 5.0  # [1/s]


def _pair(robot: Any, cfg: ControllerConfig, monkeypatch) -> tuple[QPController, QPController]:  # type: ignore[no-untyped-def]
    """The same controller with the compiled cascade, and forced onto the general one."""
    compiled = QPController(robot, cfg)
    with general_path():
        general = QPController(robot, cfg)
    assert compiled.tasks_engine != "numpy" and general.tasks_engine == "numpy"
    return compiled, general


def _home(robot: Any) -> np.ndarray:
    lim = robot.limits
    return np.clip(np.full(robot.n, 0.4), lim.q_min + 0.1, lim.q_max - 0.1)


def _pose_targets(robot: Any, rng: np.random.Generator, jump: float):  # type: ignore[no-untyped-def]
    """Pose targets around the home pose, ``jump`` [m] and ``jump`` [rad] away, each held for
    :data:`HOLD` steps."""
    T0 = robot.pose(_home(robot))
    for k in range(STEPS):
        if k % HOLD == 0:
            T = T0.copy()
            T[:3, 3] += rng.normal(size=3) * jump
            T[:3, :3] = Rotation.from_rotvec(rng.normal(size=3) * jump).as_matrix() @ T[:3, :3]
        yield T


def _same(got: Any, ref: Any, tol: float) -> None:
    """Equal command, status, scale, levels solved and level reports (module doc)."""
    np.testing.assert_allclose(got.v, ref.v, rtol=0, atol=tol)
    assert got.status is ref.status, (got.status, ref.status, ref.message)
    assert got.message == ref.message
    assert got.scale == pytest.approx(ref.scale, abs=tol)
    assert got.levels_solved == ref.levels_solved
    assert len(got.levels) == len(ref.levels)
    for a, b in zip(got.levels, ref.levels, strict=True):
        np.testing.assert_allclose(a.achieved, b.achieved, rtol=0, atol=10 * tol)
        np.testing.assert_allclose(a.commanded, b.commanded, rtol=0, atol=10 * tol)
    assert got.box.contains(got.v) and np.all(np.isfinite(got.v))
    for name in ("lo", "hi", "lo_source", "hi_source", "jerk_relaxed"):  # one box formula
        np.testing.assert_array_equal(getattr(got.box, name), getattr(ref.box, name))


def _closed_loop(
    compiled: QPController,
    general: QPController,
    make: Callable[[np.ndarray, Any], Any],
    targets: Any,
    tol: float,
    limits: tuple[Any, ...] = (),
    check: Callable[[np.ndarray, np.ndarray, Any], None] | None = None,
) -> dict[str, int]:
    """Step both controllers on the general path's closed loop and compare every step;
    ``check(q, v_prev, target)`` runs after each. Every step the general path solves without a
    fallback is answered by the compiled cascade (counted). proxqp: a lower stage that it
    fails on one path may solve on the other (:class:`qpik.solvers.ProxqpSolver`: whether it
    fails depends on the warm start), so a step either path falls back on is counted, not
    compared."""
    robot = general.robot
    q, v = _home(robot), np.zeros(robot.n)
    counts = {"active": 0, "fallback": 0, "scaled": 0, "compiled": 0, "either fell back": 0}
    flaky = general.config.solver == "proxqp"
    for target in targets:
        tasks = make(q, target)
        ref = general.step(q, v, tasks=tasks, limits=limits)
        before = compiled.compiled_steps
        got = compiled.step(q, v, tasks=tasks, limits=limits)
        counts["compiled"] += compiled.compiled_steps - before
        fell = StepStatus.FALLBACK in (got.status, ref.status)
        if flaky and fell and got.status is not ref.status:
            counts["either fell back"] += 1
            counts["fallback"] += ref.status is StepStatus.FALLBACK
            v = ref.v
            q = q + v * DT
            continue
        _same(got, ref, tol)
        if check is not None:
            check(q, v, target)
        counts["active"] += bool(ref.active.any())
        counts["fallback"] += ref.status is StepStatus.FALLBACK
        counts["scaled"] += ref.scale < 1.0
        v = ref.v
        q = q + v * DT
    assert counts["either fell back"] <= STEPS // 50
    assert counts["compiled"] >= STEPS - counts["fallback"] - counts["either fell back"]
    return counts


@pytest.mark.parametrize("form", ["plain", "limit and scalable"])
def test_weighted_position_and_manipulability_paper_arm(form: str, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """One weighted level, ``PositionTask`` + ``ManipulabilityTask`` (the ``z`` of the damping
    term) on the paper arm, toward jumping targets (gain 5 /s: the box binds); and with a
    scalable feed-forward and a two-row ``LinearLimit`` (the scaled QP with rows)."""
    robot = qpik.robots.paper_arm()
    n = robot.n
    cfg = ControllerConfig(dt=DT, damping=0.01, use_jerk=True)  # the jerk-aware box too
    compiled, general = _pair(robot, cfg, monkeypatch)
    rng = np.random.default_rng(21)
    x0 = robot.position(_home(robot))
    targets = [x0 + rng.normal(size=3) * 0.03 for k in range(STEPS // HOLD) for _ in range(HOLD)]
    G = rng.normal(size=(2, n))
    extra = form != "plain"
    limits = (LinearLimit(G, np.abs(G) @ (0.1 * robot.limits.v_max)),) if extra else ()
    scalable = np.array([0.05, 0.0, 0.02]) if extra else None  # [m/s]

    def make(q: np.ndarray, target: np.ndarray) -> list[Any]:
        return [PositionTask(target, gain=GAIN, scalable=scalable), ManipulabilityTask(gain=1.0)]

    counts = _closed_loop(compiled, general, make, targets, DIRECT_TOL, limits)
    assert counts["active"] >= STEPS // 3
    if extra:
        assert counts["scaled"] >= 5


@pytest.mark.parametrize("arm", ["panda", "example_arm7"])
def test_weighted_pose_and_posture(arm: str, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """One weighted level, ``PoseTask`` + ``PostureTask`` (weight 1e-3) on the DH Panda and on
    the URDF example arm (a TreeChain), bounds active on most steps."""
    robot = getattr(qpik.robots, arm)()
    cfg = ControllerConfig(dt=DT, damping=0.01)
    compiled, general = _pair(robot, cfg, monkeypatch)
    rng = np.random.default_rng(22)
    q_ref = _home(robot)

    def make(q: np.ndarray, target: np.ndarray) -> list[Any]:
        return [PoseTask(target, gain=GAIN), PostureTask(q_ref, gain=1.0, weight=1e-3)]

    counts = _closed_loop(compiled, general, make, _pose_targets(robot, rng, 0.1), DIRECT_TOL)
    assert counts["active"] >= STEPS // 3


class _Slab(Limit):
    """Two-sided rows ``−w ≤ g v ≤ w`` (``LimitRows.h_lo``)."""

    def __init__(self, g: np.ndarray, width: float) -> None:
        self.g, self.width = g, width

    def compute(self, robot: Any, q: np.ndarray, dt: float) -> LimitRows:
        w = np.full(self.g.shape[0], self.width)
        return LimitRows(self.g, w, -w)


FEED_FORWARD = np.array([0.2, -0.1, 0.1, 0.0, 0.2, 0.0])  # [m/s, rad/s]


@pytest.mark.parametrize("form", ["2 levels", "3 levels", "limit", "scalable"])
def test_strict_levels(form: str, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Strict pose > posture (> damping) on the Panda: with two and three levels, a
    ``LinearLimit`` (two rows, active on some steps) and a two-sided row and a scalable
    feed-forward twist (the box scales it). Each level above is the same to
    :data:`UPPER_TOL` whatever the levels below (the compiled step of the truncated tasks)."""
    robot = qpik.robots.panda()
    n = robot.n
    cfg = ControllerConfig(dt=DT, priority="strict")
    compiled, general = _pair(robot, cfg, monkeypatch)
    rng = np.random.default_rng(23)
    q_ref = _home(robot)
    G = rng.normal(size=(2, n))
    slab = _Slab(rng.normal(size=(1, n)), 0.2)
    limits = (
        (LinearLimit(G, np.abs(G) @ (0.02 * robot.limits.v_max)), slab) if form == "limit" else ()
    )
    scalable = FEED_FORWARD if form == "scalable" else None
    seen = {"moved": 0, "row active": 0, "slab active": 0}

    def make(q: np.ndarray, target: np.ndarray) -> list[list[Any]]:
        levels = [[PoseTask(target, gain=GAIN, scalable=scalable)], [PostureTask(q_ref)]]
        return [*levels, [DampingTask()]] if form != "2 levels" else levels

    def check(q: np.ndarray, v: np.ndarray, target: np.ndarray) -> None:
        full = make(q, target)
        res = [compiled.step(q, v, tasks=full[:k], limits=limits) for k in range(1, len(full) + 1)]
        if any(r.status is StepStatus.FALLBACK for r in res):
            return
        rows = [robot.pose_jacobian(q), np.eye(n)]
        for k in range(1, len(full)):  # levels 0..k-1 with and without level k below them
            for j in range(k):
                np.testing.assert_allclose(
                    rows[j] @ res[k].v, rows[j] @ res[k - 1].v, rtol=0, atol=UPPER_TOL
                )
        seen["moved"] += float(np.max(np.abs(res[1].v - res[0].v))) > 1e-3
        if limits:
            seen["row active"] += float(np.max(G @ res[-1].v - limits[0].h)) > -1e-9
            seen["slab active"] += float(np.max(np.abs(slab.g @ res[-1].v))) > 0.2 - 1e-9

    targets = _pose_targets(robot, rng, 0.1)
    counts = _closed_loop(compiled, general, make, targets, DIRECT_TOL, limits, check)
    assert counts["active"] >= STEPS // 3
    if form != "scalable":  # the feed-forward presses stage 1 into the box: little room below
        assert seen["moved"] >= 3
    if form == "limit":
        assert seen["row active"] >= 10 and seen["slab active"] >= 3
    if form == "scalable":
        assert counts["scaled"] >= 5


OTHER_SOLVERS = [s for s in ("proxqp", "osqp", "quadprog") if s in qpik.available_solvers()]


@pytest.mark.parametrize("solver", OTHER_SOLVERS)
def test_strict_levels_with_another_solver(solver: str, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """The compiled stage assembly feeding another solver (module doc): strict pose > posture >
    damping with a ``LinearLimit`` on the Panda, the general path's command to the polish's
    accuracy, every step answered."""
    robot = qpik.robots.panda()
    n = robot.n
    cfg = ControllerConfig(dt=DT, priority="strict", solver=solver)
    compiled, general = _pair(robot, cfg, monkeypatch)
    assert compiled.tasks_engine == solver
    rng = np.random.default_rng(24)
    q_ref = _home(robot)
    G = rng.normal(size=(2, n))
    limits = (LinearLimit(G, np.abs(G) @ (0.02 * robot.limits.v_max)),)

    def make(q: np.ndarray, target: np.ndarray) -> list[list[Any]]:
        return [[PoseTask(target, gain=GAIN)], [PostureTask(q_ref)], [DampingTask()]]

    targets = list(_pose_targets(robot, rng, 0.1))
    counts = _closed_loop(compiled, general, make, targets, POLISHED_ACCURACY, limits)
    assert counts["active"] >= STEPS // 3


class _Replaced:
    """A solver standing in for the controller's (what tests/test_faults.py injects)."""

    def __init__(self, inner: Any) -> None:
        self.inner, self.name, self.calls = inner, f"replaced({inner.name})", 0

    def reset(self) -> None:
        self.inner.reset()

    def solve(self, qp):  # type: ignore[no-untyped-def]
        self.calls += 1
        return self.inner.solve(qp)


def test_failures_and_replaced_solvers_go_to_the_general_cascade(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Infeasible limit rows (stage 1 fails): the compiled cascade gives the step back and the
    general one reports its fallback, exactly as without the compiled path; a replaced stage-1
    or stage-2 solver keeps every step on the general cascade."""
    robot = qpik.robots.panda()
    n = robot.n
    cfg = ControllerConfig(dt=DT, priority="strict")
    compiled, general = _pair(robot, cfg, monkeypatch)
    q, v = _home(robot), np.zeros(n)
    target = robot.pose(q)
    target[:3, 3] += 1e-3  # [m]
    tasks = [[PoseTask(target, gain=GAIN)], [PostureTask(q + 0.01)]]
    e0 = np.eye(n)[:1]
    infeasible = (LinearLimit(np.vstack([e0, -e0]), np.array([-1.0, -1.0])),)  # 1 ≤ v_0 ≤ -1
    before = compiled.compiled_steps
    got = compiled.step(q, v, tasks=tasks, limits=infeasible)
    ref = general.step(q, v, tasks=tasks, limits=infeasible)
    assert ref.status is StepStatus.FALLBACK and compiled.compiled_steps == before
    _same(got, ref, 0.0)
    for attr in ("solver", "_stage2"):
        ctrl = QPController(robot, cfg)
        replaced = _Replaced(getattr(ctrl, attr))
        setattr(ctrl, attr, replaced)
        for _ in range(3):
            res = ctrl.step(q, v, tasks=tasks)
            assert res.status is not StepStatus.FALLBACK
        assert ctrl.compiled_steps == 0, attr
        assert replaced.calls >= 3 or attr == "_stage2"  # stage 2 may need no solve
        _same(res, general.step(q, v, tasks=tasks), 0.0)


@pytest.mark.parametrize("solver", OTHER_SOLVERS)
def test_strict_u_form_with_another_solver(solver: str, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """The ``u`` form's strict step (the task, then ``z``) with another solver, through the
    compiled stage assembly: with the gradient ``z``, a task weight and task scaling in turn
    (user rows: the tasks-form test above), on the paper arm's closed loop; the general path's
    command to the polish's accuracy, every step answered but those it falls back on."""
    robot = qpik.robots.paper_arm()
    n = robot.n
    cfg = ControllerConfig(priority="strict", nullspace_gain=1.0, dt=DT, solver=solver)
    compiled, general = _pair(robot, cfg, monkeypatch)
    rng = np.random.default_rng(25)
    forms = [{}, {"W": np.diag([2.0, 1.0, 0.5])}, {"u_scalable": np.array([0.05, 0.0, 0.02])}]
    q, v = _home(robot), np.zeros(n)
    x0 = robot.position(q)
    solved, active, fallbacks, disagree = 0, 0, 0, 0
    for k in range(STEPS):
        if k % HOLD == 0:
            target = x0 + rng.normal(size=3) * 0.01
        u = GAIN * (target - robot.position(q))
        kw = forms[k % len(forms)]
        ref = general.step(q, v, u, **kw)
        before = compiled.compiled_steps
        got = compiled.step(q, v, u, **kw)
        solved += compiled.compiled_steps - before
        if solver == "proxqp" and StepStatus.FALLBACK in (got.status, ref.status):
            disagree += got.status is not ref.status  # see _closed_loop
        else:
            _same(got, ref, POLISHED_ACCURACY)
        fallbacks += ref.status is StepStatus.FALLBACK
        active += bool(ref.active.any())
        v = ref.v
        q = q + v * DT
    assert solved >= STEPS - fallbacks - disagree and disagree <= STEPS // 50
    assert active >= STEPS // 3


def test_many_shapes_keep_a_bounded_cache(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """A step per number of limit rows, 1 to ``MAX_SHAPES + 4``: each a new shape (buffer and
    daqp workspaces), the oldest dropped past ``MAX_SHAPES``; every step still the general
    path's, and the shapes seen first solve again after being dropped."""
    from qpik.engine.levels import MAX_SHAPES

    robot = qpik.robots.panda()
    n = robot.n
    compiled, general = _pair(robot, ControllerConfig(dt=DT, priority="strict"), monkeypatch)
    rng = np.random.default_rng(26)
    q, v = _home(robot), np.zeros(n)
    target = robot.pose(q)
    target[:3, 3] += 0.02  # [m]
    tasks = [[PoseTask(target, gain=GAIN)], [PostureTask(q + 0.1)], [DampingTask()]]
    G = rng.normal(size=(MAX_SHAPES + 4, n))
    h = np.abs(G) @ (0.05 * robot.limits.v_max)
    for p in [*range(1, MAX_SHAPES + 5), 1, 2]:
        limits = (LinearLimit(G[:p], h[:p]),)
        got = compiled.step(q, v, tasks=tasks, limits=limits)
        _same(got, general.step(q, v, tasks=tasks, limits=limits), DIRECT_TOL)
        assert len(compiled._levels._spaces) <= MAX_SHAPES
    assert compiled.compiled_steps == MAX_SHAPES + 6


def test_strict_position_then_the_z_stage(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Strict ``[[PositionTask], [ManipulabilityTask]]`` on the paper arm: one level with rows,
    then the final ``z`` stage (``min ½‖v − z‖²`` keeping it), with daqp's C routines."""
    robot = qpik.robots.paper_arm()
    compiled, general = _pair(robot, ControllerConfig(dt=DT), monkeypatch)
    rng = np.random.default_rng(27)
    x0 = robot.position(_home(robot))
    targets = [x0 + rng.normal(size=3) * 0.01 for k in range(STEPS // HOLD) for _ in range(HOLD)]

    def make(q: np.ndarray, target: np.ndarray) -> list[list[Any]]:
        return [[PositionTask(target, gain=GAIN)], [ManipulabilityTask(gain=1.0)]]

    counts = _closed_loop(compiled, general, make, targets, DIRECT_TOL)
    assert counts["active"] >= STEPS // 3
