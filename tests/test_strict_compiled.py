"""The compiled strict cascade (qpik.compiled.general_kernels) against the general one
(qpik.hierarchy), and the Lawson–Hanson kernel against scipy.

Tolerances. Both paths build every stage with the same kernels (qpik.compiled.strict_kernels,
qpik.compiled.qp_kernels); they differ by the kinematics' rounding (compiled against numpy,
~1e-16 relative), by the padding of the compiled ``z`` stage to fixed sizes, and by the
general path's polish of daqp's point. daqp is a direct active-set method: on the same active
set both solve the same linear systems, so with the stages' conditioning (cond(P) ≤ 1e6 in
stage 1, ``P = I`` in the ``z`` stage) the commands agree to 1e6 · 1e-16 · 10 rad/s = 1e-9
rad/s. The level above moves by at most ``√d · TASK_TOL`` (``qpik.qp.keep_levels``: ≤ 3e-8
m/s here) plus the snap to the box edges (``ACTIVE_TOL`` = 1e-9 rad/s per joint), far inside
1e-6.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from scipy.optimize import nnls

import qpik
from qpik import ControllerConfig, QPController, hotpath
from qpik.bounds import JointBox
from qpik.compiled import strict_kernels
from qpik.hierarchy import center_is_optimal
from qpik.qp import LevelRows, Subspace, keep_levels, level_qp
from qpik.step import StepStatus
from qpik.tasks.base import TaskRows
from qpik.testing import general_path

pytestmark = pytest.mark.skipif(
    not hotpath.HAVE_NUMBA, reason="the compiled strict step needs numba (qpik[fast])"
)

DIRECT_TOL = 1e-9  # [rad/s] daqp on both paths (module doc)
UPPER_TOL = 1e-6  # [task units] the level above, moved by the z stage (module doc)
HOLD = 100  # steps a target is held
STEPS = 300
DT = 1e-2  # [s] (at 1 ms the acceleration box is so narrow that stage 1 nearly always
# presses v̄ into a vertex: the z stage would only ever take its centre check)


def _pair(robot, cfg, monkeypatch):  # type: ignore[no-untyped-def]
    """The same controller with the compiled path, and forced onto the general path."""
    hot = QPController(robot, cfg)
    with general_path():
        general = QPController(robot, cfg)
    assert hot.engine != "numpy" and general.engine == "numpy"
    return hot, general


@pytest.mark.parametrize("run", ["compiled", "plain"])
def test_nnls_kernel_matches_scipy(run: str) -> None:
    """Random problems, over- and under-determined: the same residual as scipy's NNLS (to
    1e-10 relative: both are exact active-set methods), ``x ≥ 0``, and the same ``x`` where
    the solution is unique (full column rank)."""
    kernels = strict_kernels if run == "compiled" else strict_kernels.plain_run()
    rng = np.random.default_rng(3)
    for _ in range(200):
        m, k = int(rng.integers(1, 9)), int(rng.integers(1, 9))
        A = rng.normal(size=(m, k))
        b = rng.normal(size=m)
        if rng.random() < 0.3:  # a consistent one, some entries at the bound
            b = A @ np.where(rng.random(k) < 0.5, 0.0, rng.uniform(0.1, 1.0, k))
        x = np.empty(k)
        res = kernels.nnls_kernel(A, b, x)
        x_ref, res_ref = nnls(A, b)
        assert np.all(x >= 0.0)
        assert res == pytest.approx(np.linalg.norm(A @ x - b), abs=1e-12)
        assert res == pytest.approx(res_ref, rel=1e-10, abs=1e-12)
        if m >= k and np.linalg.matrix_rank(A) == k:
            np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-9)


@pytest.mark.parametrize("run", ["compiled", "plain"])
def test_lstsq_columns_is_the_pseudo_inverse_solution(run: str) -> None:
    """The least-squares solve of the NNLS on chosen columns (wide, tall, rank-deficient: a
    repeated and a zero column) against numpy's pseudo-inverse, an independent LAPACK SVD:
    the same minimum-norm solution to 1e-12 relative, in both runs."""
    run_ns = strict_kernels if run == "compiled" else strict_kernels.plain_run()
    rng = np.random.default_rng(11)
    for trial in range(100):
        m, k = int(rng.integers(1, 9)), int(rng.integers(2, 10))
        A = rng.normal(size=(m, k))
        if trial % 3 == 0:
            A[:, 1] = A[:, 0]  # a repeated column
        if trial % 5 == 0:
            A[:, -1] = 0.0  # a zero column
        b = rng.normal(size=m)
        cols = np.sort(rng.choice(k, size=int(rng.integers(1, k + 1)), replace=False))
        sub = A[:, cols]
        want = np.linalg.pinv(sub, rcond=1e-14) @ b
        U, V, w, s = np.empty((m, k)), np.empty((k, k)), np.empty(k), np.empty(k)
        run_ns.lstsq_columns(A, b, cols.astype(np.int64), U, V, w, s)
        got = s[: cols.shape[0]]
        scale = max(1.0, float(np.abs(want).max()))
        np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-12 * scale)


@pytest.mark.parametrize("run", ["compiled", "plain"])
def test_right_singular_kernel_matches_numpy_svd(run: str) -> None:
    """One-sided Jacobi against LAPACK's SVD on random matrices, rank-deficient ones (up to a
    1e-12 perturbation) included: the singular values to 1e-13 relative to ``σ_max``, ``V``
    orthogonal and ``a V`` of orthogonal columns of norms ``σ`` (both to 1e-13: a few
    rotations' rounding); and :func:`qpik.qp.keep_levels` keeps exactly the null space of a
    full-rank task in a wide box (``d = n − k``, ``a N = 0``)."""
    kernels = strict_kernels if run == "compiled" else strict_kernels.plain_run()
    rng = np.random.default_rng(4)
    for _ in range(100):
        k, n = int(rng.integers(1, 10)), int(rng.integers(2, 8))
        a = rng.normal(size=(k, n))
        if rng.random() < 0.5:
            r = int(rng.integers(1, min(k, n) + 1))
            a = rng.normal(size=(k, r)) @ rng.normal(size=(r, n))
            a[0] += rng.normal(size=n) * 10.0 ** rng.uniform(-12, -3)
        V, sig = np.empty((n, n)), np.empty(n)
        kernels.right_singular_kernel(a, V, sig)
        ref = np.zeros(n)
        s = np.linalg.svd(a, compute_uv=False)[:n]
        ref[: s.shape[0]] = s
        np.testing.assert_allclose(np.sort(sig)[::-1], ref, rtol=0, atol=1e-13 * ref[0])
        np.testing.assert_allclose(V.T @ V, np.eye(n), rtol=0, atol=1e-13)
        B = a @ V
        np.testing.assert_allclose(B.T @ B, np.diag(sig**2), rtol=0, atol=1e-13 * ref[0] ** 2)
    wide = JointBox.unbounded(7)
    box = JointBox(-np.ones(7), np.ones(7), wide.lo_source, wide.hi_source, wide.jerk_relaxed)
    a = rng.normal(size=(3, 7))
    keep = keep_levels([a], np.zeros(7), box, task_tol=1e-8, min_width=1e-6)
    assert keep.N.shape == (7, 4) and np.all(keep.half_width == np.inf)
    np.testing.assert_allclose(a @ keep.N, 0.0, atol=1e-13)
    np.testing.assert_allclose(keep.N.T @ keep.N, np.eye(4), atol=1e-13)


def test_center_check_agrees_with_solving_the_stage() -> None:
    """:func:`qpik.hierarchy.center_is_optimal` on ``z`` stages (``P = I``, so ``y* = 0``
    exactly when the KKT conditions hold at 0) whose centre ``v̄`` sits on box edges: it says
    "optimal" exactly when daqp's solution of the stage is ``y* = 0`` (to 1e-8 rad/s; the
    stages drawn here have ``‖y*‖`` either 0 or ≥ 1e-3), both outcomes occurring."""
    rng = np.random.default_rng(7)
    solver = qpik.solvers.make_solver("daqp")
    n, outcomes = 5, {True: 0, False: 0}
    flags = np.zeros(n, dtype=np.int8)
    for _ in range(200):
        lo, hi = -rng.uniform(0.1, 1.0, n), rng.uniform(0.1, 1.0, n)
        center = rng.uniform(lo, hi)
        at = rng.random(n) < 0.6
        center = np.where(at, np.where(rng.random(n) < 0.5, lo, hi), center)
        box = JointBox(lo, hi, flags, flags, np.zeros(n, dtype=bool))
        N = np.linalg.qr(rng.normal(size=(n, 2)))[0]
        keep = Subspace(center, N, np.full(2, np.inf))
        rows = LevelRows(np.zeros((0, n)), np.zeros(0))
        qp = level_qp(rows, rng.normal(size=n), 1.0, box, keep=keep)
        y = solver.solve(qp).x
        optimal = center_is_optimal(qp)
        outcomes[optimal] += 1
        if optimal:
            assert np.linalg.norm(y) <= 1e-8
        else:
            assert np.linalg.norm(y) >= 1e-3
    assert min(outcomes.values()) >= 20


def _targets(x0: np.ndarray, count: int, rng: np.random.Generator, jump: float):  # type: ignore[no-untyped-def]
    """Position targets, each held for ``HOLD`` steps, ``jump`` [m] around ``x0``."""
    target = x0
    for k in range(count):
        if k % HOLD == 0:
            target = x0 + rng.normal(size=3) * jump
        yield target


def test_strict_position_compiled_equals_general(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """The paper arm's strict ``u`` form along a closed loop (gain 5 /s toward jumping
    targets, bounds active on most steps), with the gradient ``z`` and, with ``z`` a posture
    term, a weight, user rows and task scaling in turn: the command, status and scale of the
    general cascade, to 1e-9 (and the general path's own answer where its stage 1 fails:
    infeasible user rows); the task rows are the same whatever ``z`` the lower stage follows
    (to 1e-6), while the command does change with it."""
    robot = qpik.robots.paper_arm()
    cfg = ControllerConfig(priority="strict", nullspace_gain=1.0, dt=DT)
    hot, general = _pair(robot, cfg, monkeypatch)
    n = robot.n
    rng = np.random.default_rng(11)
    q_ref = np.full(n, 0.4)
    q, v = q_ref.copy(), np.zeros(n)
    G = rng.normal(size=(2, n))
    forms = [
        {},  # z = k ∇w (k = 1)
        {"W": np.diag([2.0, 1.0, 0.5])},
        {"G": G, "h": np.abs(G) @ (0.5 * robot.limits.v_max)},
        {"u_scalable": np.array([0.05, 0.0, 0.02])},
    ]
    active, scaled, moved, fallbacks = 0, 0, 0, 0
    for k, target in enumerate(_targets(robot.position(q), STEPS, rng, 0.01)):
        u = 5.0 * (target - robot.position(q))
        kw = forms[k % len(forms)]
        z = None if not kw else 1.0 * (q_ref - q)  # K_p = 1 /s
        r_gen = general.step(q, v, u, z, **kw)
        r_hot = hot.step(q, v, u, z, **kw)
        if r_gen.status is StepStatus.FALLBACK:  # the general path decided, the same way
            assert not isinstance(r_hot, hotpath.HotStepResult)
            assert r_hot.status is StepStatus.FALLBACK and r_hot.message == r_gen.message
            np.testing.assert_array_equal(r_hot.v, r_gen.v)
            fallbacks += 1
            v = r_gen.v
            q = q + v * DT
            continue
        assert isinstance(r_hot, hotpath.HotStepResult)
        np.testing.assert_allclose(r_hot.v, r_gen.v, rtol=0, atol=DIRECT_TOL)
        assert r_hot.status is r_gen.status
        assert r_hot.scale == pytest.approx(r_gen.scale, abs=1e-7)
        assert r_hot.levels_solved == r_gen.levels_solved
        assert r_hot.box.contains(r_hot.v)
        J = robot.jacobian(q)
        other = hot.step(q, v, u, rng.normal(size=n), **kw)  # another lower stage
        np.testing.assert_allclose(J @ other.v, J @ r_hot.v, rtol=0, atol=UPPER_TOL)
        moved += float(np.max(np.abs(other.v - r_hot.v))) > 1e-3
        active += bool(r_gen.active.any())
        scaled += r_gen.scale < 1.0
        v = r_gen.v
        q = q + v * DT
    assert fallbacks <= STEPS // 20  # infeasible user rows: stage 1 fails on both paths
    assert active >= STEPS // 3 and scaled >= 3 and moved >= 30


@dataclass(frozen=True)
class _Rows:
    """A task with given rows ``J``, ``u`` (the ``u`` form's task as a tasks-form level)."""

    J: np.ndarray
    u: np.ndarray

    def compute(self, robot: object, q: np.ndarray) -> TaskRows:
        return TaskRows(self.J, self.u, np.ones(self.u.shape[0]))


@dataclass(frozen=True)
class _Z:
    """A null-space term with the given ``z`` [rad/s]."""

    z: np.ndarray
    nullspace = True

    def compute(self, robot: object, q: np.ndarray) -> TaskRows:
        n = self.z.shape[0]
        return TaskRows(np.eye(n), self.z, np.ones(n))


def test_strict_pose_compiled_equals_general(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """The Panda's 6-row pose task (``J = [J_v; J_ω]``) > posture ``z = K_p (q_ref − q)``:
    ``step_general`` against the general cascade of the same rows (tasks form), to 1e-9, on a
    closed loop with bounds active; and the pose rows are the same whatever ``z`` the lower
    stage follows (to 1e-6), while the command does change with it."""
    robot = qpik.robots.panda()
    cfg = ControllerConfig(priority="strict", dt=DT)
    hot, general = _pair(robot, cfg, monkeypatch)
    n = robot.n
    rng = np.random.default_rng(12)
    lim = robot.limits
    q_ref = np.clip(np.full(n, 0.4), lim.q_min + 0.1, lim.q_max - 0.1)
    q, v = q_ref.copy(), np.zeros(n)
    omega = np.zeros(3)
    active, moved = 0, 0
    for k, target in enumerate(_targets(robot.position(q), STEPS, rng, 0.1)):
        if k % HOLD == 0:
            omega = rng.normal(size=3) * 0.1  # [rad/s]
        u6 = np.concatenate([5.0 * (target - robot.position(q)), omega])
        z = 1.0 * (q_ref - q)  # K_p = 1 /s
        r_hot = hot._hot.step_general(q, v, u6, z)
        J6 = robot.pose_jacobian(q)
        r_gen = general.step(q, v, tasks=[[_Rows(J6, u6), _Z(z)]])
        assert r_gen.status is not StepStatus.FALLBACK
        assert isinstance(r_hot, hotpath.HotStepResult)
        np.testing.assert_allclose(r_hot.v, r_gen.v, rtol=0, atol=DIRECT_TOL)
        assert r_hot.status is r_gen.status
        assert r_hot.box.contains(r_hot.v)
        other = hot._hot.step_general(q, v, u6, rng.normal(size=n))  # another lower stage
        np.testing.assert_allclose(J6 @ other.v, J6 @ r_hot.v, rtol=0, atol=UPPER_TOL)
        moved += float(np.max(np.abs(other.v - r_hot.v))) > 1e-3
        active += bool(r_gen.active.any())
        v = r_gen.v
        q = q + v * DT
    assert active >= STEPS // 2 and moved >= 15
