"""QPController against the closed form, with bounds, strict priority, feasibility, fallback."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_q

import qpik
from qpik import ControllerConfig, DLSController, QPController, StepStatus, dls_step
from qpik.robots import BUILTIN
from qpik.solvers import QPOutcome

SOLVERS = qpik.available_solvers()
# Limits so loose that no bound can be active in one step from rest: equivalence conditions.
LOOSE = {"v_max": 1e4, "a_max": 1e9}
DAMPINGS = [1e-3, 1e-2]  # [m]


def _interior_q(robot: qpik.robots.DHChain, rng: np.random.Generator) -> np.ndarray:
    return random_q(robot, rng, margin=0.3)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("fast", [True, False])
@pytest.mark.parametrize("arm", sorted(BUILTIN))
def test_weighted_qp_equals_closed_form_without_active_bounds(
    solver: str, fast: bool, arm: str
) -> None:
    robot = BUILTIN[arm]()
    rng = np.random.default_rng(hash((solver, arm)) % 2**32)
    worst = 0.0
    for lam in DAMPINGS:
        cfg = ControllerConfig(
            solver=solver, fast_path=fast, damping=lam, nullspace_gain=50.0, limits=LOOSE
        )
        ctrl = QPController(robot, cfg)
        for _ in range(8):
            q = _interior_q(robot, rng)
            u = rng.normal(size=3) * 0.05  # [m/s]
            res = ctrl.step(q, np.zeros(robot.n), u)
            _x, J, _w, grad = robot.kinematics(q)
            ref = dls_step(J, u, lam, 50.0 * grad)
            assert res.status is StepStatus.OPTIMAL, res.message
            worst = max(worst, float(np.abs(res.v - ref).max()))
    assert worst <= 1e-6, f"{solver} (fast={fast}) on {arm}: max |v_qp − v_dls| = {worst:.3e}"


def _kkt_violation(P: np.ndarray, c: np.ndarray, v: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """Max violation of the box-QP optimality conditions at v (gradient sign at active bounds)."""
    g = P @ v + c
    at_lo = v <= lo + 1e-9
    at_hi = v >= hi - 1e-9
    free = ~(at_lo | at_hi)
    viol = np.concatenate([np.abs(g[free]), np.maximum(-g[at_lo], 0), np.maximum(g[at_hi], 0)])
    return float(viol.max()) if viol.size else 0.0


@pytest.mark.parametrize("solver", SOLVERS)
def test_bounded_step_is_feasible_and_optimal(solver: str) -> None:
    robot = qpik.robots.paper_arm()  # v_max 1 rad/s, a_max 10 rad/s²
    rng = np.random.default_rng(5)
    lam = 0.01
    ctrl = QPController(robot, ControllerConfig(solver=solver, damping=lam, nullspace_gain=50.0))
    ref_ctrl = QPController(
        robot, ControllerConfig(solver="quadprog", damping=lam, nullspace_gain=50.0)
    )
    n_limited = 0
    for _ in range(20):
        q = _interior_q(robot, rng)
        v_prev = rng.uniform(-0.9, 0.9, robot.n)
        u = rng.normal(size=3) * 0.5  # fast command: bounds become active
        res = ctrl.step(q, v_prev, u)
        box = res.box
        assert np.all(res.v >= box.lo - 1e-9) and np.all(res.v <= box.hi + 1e-9)
        assert res.status in (StepStatus.OPTIMAL, StepStatus.BOUND_LIMITED)
        n_limited += res.status is StepStatus.BOUND_LIMITED
        _x, J, _w, grad = robot.kinematics(q)
        P = J.T @ J + lam**2 * np.eye(robot.n)
        c = -J.T @ u - lam**2 * 50.0 * grad
        # gradient scale here is ‖P‖·|v| ~ 1e-2; 1e-8 is well inside solver tolerance
        assert _kkt_violation(P, c, res.v, box.lo, box.hi) < 1e-8
        np.testing.assert_allclose(res.v, ref_ctrl.step(q, v_prev, u).v, atol=1e-6)
    assert n_limited >= 10  # the test really exercised active bounds


def test_strict_priority_keeps_the_task_that_weighted_trades_away() -> None:
    robot = qpik.robots.paper_arm(v_max=5.0, a_max=1e4)
    q = np.array([0.3, 0.6, -0.4, 0.5, 0.2])
    u = np.array([0.01, -0.02, 0.015])  # [m/s], reachable
    z = np.full(robot.n, 2.0)  # a strong secondary velocity [rad/s]
    base = {"damping": 0.02, "solver": "daqp"}
    weighted = QPController(robot, ControllerConfig(**base, priority="weighted"))
    strict = QPController(robot, ControllerConfig(**base, priority="strict"))
    J = robot.jacobian(q)
    rw = weighted.step(q, np.zeros(5), u, z)
    rs = strict.step(q, np.zeros(5), u, z)
    err_w = np.linalg.norm(J @ rw.v - u)
    err_s = np.linalg.norm(J @ rs.v - u)
    assert err_w > 1e-3  # weighted: λ²(JJᵀ+λ²)⁻¹(u − Jz) ≠ 0, the task gives way to z
    assert err_s < 1e-7  # strict: the task is kept exactly
    assert rs.box.contains(rs.v, 1e-12)
    # and the secondary objective is still served inside the task's null space
    v_task_only = strict.step(q, np.zeros(5), u, np.zeros(5)).v
    assert np.linalg.norm(rs.v - z) < np.linalg.norm(v_task_only - z)


@pytest.mark.parametrize("solver", SOLVERS)
def test_strict_matches_weighted_without_bounds_as_damping_vanishes(solver: str) -> None:
    robot = qpik.robots.paper_arm(v_max=1e3, a_max=1e9)
    rng = np.random.default_rng(8)
    q = _interior_q(robot, rng)
    u, z = rng.normal(size=3) * 0.02, rng.normal(size=5) * 0.1
    strict = QPController(robot, ControllerConfig(solver=solver, priority="strict"))
    J = robot.jacobian(q)
    pinv = np.linalg.pinv(J)
    expected = pinv @ u + (np.eye(5) - pinv @ J) @ z  # the λ → 0 limit of the weighted form
    # Stage 1's ε = 1e-5 m leaves a task shortfall ε²/σ_min² ≈ 1.2e-7 of ‖u‖ (σ_min ≈ 0.029 m
    # here), i.e. |Δv| ≲ ‖u‖ ε² / σ_min³ ≈ 1e-7 rad/s: 1e-6 leaves room for solver tolerance.
    np.testing.assert_allclose(strict.step(q, np.zeros(5), u, z).v, expected, atol=1e-6)


@pytest.mark.parametrize("arm", sorted(BUILTIN))
def test_recursive_feasibility_over_10000_steps(arm: str) -> None:
    robot = BUILTIN[arm]()
    lim = robot.limits
    dt = 1e-3
    rng = np.random.default_rng(21)
    ctrl = QPController(robot, ControllerConfig(damping=0.01, nullspace_gain=0.0, dt=dt))
    q = random_q(robot, rng, margin=0.05)
    v = np.zeros(robot.n)
    scale = float(np.linalg.norm(robot.position(np.zeros(robot.n)))) + 0.1
    for k in range(10_000):
        if k % 500 == 0:  # random target switch, often unreachable
            target = rng.normal(size=3) * scale
            z = rng.normal(size=robot.n) * 3.0  # secondary motion pushing joints into limits
        x = robot.position(q)
        res = ctrl.step(q, v, 20.0 * (target - x), z)
        assert np.all(res.box.lo <= res.box.hi)
        assert np.all(np.isfinite(res.v))
        assert np.all(np.abs(res.v) <= lim.v_max * (1 + 1e-12))
        assert np.all(np.abs(res.v - v) <= lim.a_max * dt * (1 + 1e-9))
        v = res.v
        q = q + v * dt
        assert np.all(q <= lim.q_max + 1e-12) and np.all(q >= lim.q_min - 1e-12), (k, q)


def test_start_outside_limits_returns_within_acceleration_bound() -> None:
    robot = qpik.robots.paper_arm()
    lim = robot.limits
    dt = 1e-3
    ctrl = QPController(robot, ControllerConfig(dt=dt))
    q = np.array([0.0, 0.3, lim.q_max[2] + 0.05, 0.2, 0.1])  # joint 3 beyond q_max
    v = np.array([0.0, 0.0, 0.5, 0.0, 0.0])  # and still moving outward
    inside_at = None
    for k in range(2000):
        res = ctrl.step(q, v, np.zeros(3))
        assert np.all(np.abs(res.v - v) <= lim.a_max * dt * (1 + 1e-9))
        v = res.v
        q = q + v * dt
        if inside_at is None and q[2] <= lim.q_max[2]:
            inside_at = k
    assert inside_at is not None
    # braking 0.5 rad/s then returning 0.05 rad at 10 rad/s²: well under one second
    assert inside_at * dt < 0.3
    assert q[2] <= lim.q_max[2]


class _FaultySolver:
    name = "faulty"

    def __init__(self, mode: str, n: int) -> None:
        self.mode, self.n = mode, n

    def reset(self) -> None:
        pass

    def solve(self, qp):
        if self.mode == "raise":
            raise RuntimeError("injected")
        if self.mode == "none":
            return QPOutcome(None, False, "injected failure")
        if self.mode == "nan":
            return QPOutcome(np.full(qp.n, np.nan), True)
        if self.mode == "outside":
            return QPOutcome(qp.ub + 1.0, True)
        if self.mode == "found_but_none":
            return QPOutcome(None, True)
        raise AssertionError(self.mode)


@pytest.mark.parametrize("mode", ["raise", "none", "nan", "outside", "found_but_none"])
@pytest.mark.parametrize("priority", ["weighted", "strict"])
def test_solver_fault_engages_fallback_inside_the_box(mode: str, priority: str) -> None:
    robot = qpik.robots.paper_arm()
    ctrl = QPController(robot, ControllerConfig(priority=priority, nullspace_gain=50.0))
    ctrl.solver = _FaultySolver(mode, robot.n)
    q = np.array([0.2, 0.5, 0.4, -0.3, 0.6])
    v_prev = np.array([0.5, -0.9, 0.2, 0.0, 0.99])
    res = ctrl.step(q, v_prev, np.array([0.3, -0.2, 0.4]))
    assert res.status is StepStatus.FALLBACK
    assert res.message
    assert np.all(np.isfinite(res.v))
    assert res.box.contains(res.v)
    # the fallback is the closed form scaled uniformly about the box point nearest zero
    _x, J, _w, grad = robot.kinematics(q)
    v_dls = dls_step(J, np.array([0.3, -0.2, 0.4]), 0.01, 50.0 * grad)
    c = res.box.clip(np.zeros(5))
    d, dv = v_dls - c, res.v - c
    alpha = dv[np.argmax(np.abs(d))] / d[np.argmax(np.abs(d))]
    np.testing.assert_allclose(dv, alpha * d, atol=1e-12)
    assert 0.0 <= alpha <= 1.0


def test_unknown_and_missing_solver_errors_list_installed() -> None:
    robot = qpik.robots.paper_arm()
    with pytest.raises(qpik.SolverNotFoundError, match="installed solvers") as info:
        QPController(robot, ControllerConfig(solver="no_such_solver"))
    assert "daqp" in str(info.value)
    with pytest.raises(qpik.SolverNotFoundError, match=r"pip install qpik\[clarabel\]|installed"):
        from qpik.solvers import _check_name

        _check_name("gurobi")


def test_dls_controller_matches_dls_step() -> None:
    robot = qpik.robots.panda()
    rng = np.random.default_rng(4)
    ctrl = DLSController(robot, ControllerConfig(damping=0.02, nullspace_gain=10.0))
    q = _interior_q(robot, rng)
    u = rng.normal(size=3) * 0.1
    _x, J, _w, grad = robot.kinematics(q)
    np.testing.assert_allclose(
        ctrl.step(q, np.zeros(7), u).v, dls_step(J, u, 0.02, 10.0 * grad), atol=1e-14
    )


def test_step_rejects_bad_input_before_any_state_change() -> None:
    robot = qpik.robots.paper_arm()
    ctrl = QPController(robot, ControllerConfig())
    q = np.zeros(5)
    with pytest.raises(qpik.InvalidInputError, match="q must have shape"):
        ctrl.step(np.zeros(4), np.zeros(5), np.zeros(3))
    with pytest.raises(qpik.InvalidInputError, match="u must be finite"):
        ctrl.step(q, np.zeros(5), np.array([np.nan, 0, 0]))
    with pytest.raises(qpik.InvalidInputError, match="v_prev must be finite"):
        ctrl.step(q, np.full(5, np.inf), np.zeros(3))
    with pytest.raises(qpik.InvalidInputError, match="G and h"):
        ctrl.step(q, np.zeros(5), np.zeros(3), G=np.ones((1, 5)))


def test_task_scaling_slows_down_along_the_direction() -> None:
    robot = qpik.robots.paper_arm()  # v_max = 1 rad/s
    q = np.array([0.3, 0.6, -0.4, 0.5, 0.2])
    ctrl = QPController(robot, ControllerConfig(damping=0.005))
    direction = np.array([1.0, -0.5, 0.3]) / np.linalg.norm([1.0, -0.5, 0.3])
    v_prev = np.zeros(5)
    for _ in range(300):  # ramp up to the velocity limit
        res = ctrl.step(q, v_prev, np.zeros(3), np.zeros(5), u_scalable=5.0 * direction)
        v_prev = res.v
    J = robot.jacobian(q)
    achieved = J @ res.v
    assert res.scale < 0.5  # 5 m/s is far beyond what 1 rad/s joints give
    assert res.status is StepStatus.BOUND_LIMITED
    # the achieved task velocity keeps the commanded direction
    # miss ≈ μ‖u_s‖ = 1e-5 · 5 m/s against ~0.03 m/s achieved: cos ≥ 1 − (1.7e-3)²/2
    cos = achieved @ direction / np.linalg.norm(achieved)
    assert cos > 0.9999
