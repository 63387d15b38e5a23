"""Status honesty of every solver: a step with no bound active is the closed form to 1e-6 rad/s.

The controller calls a step OPTIMAL when no component of the solution lies within
``ACTIVE_TOL`` of a box edge (``qpik.controller``). These tests apply that same test to each
solver's answer of the weighted QP (``solver.solve(qp)``), over random seeded states of the
paper arm and the Panda at damping 1e-4 … 1 m, and check it against the closed form
``dls_step`` (``docs/design.md`` §4): with nothing active the answer must equal it to
``OPTIMAL_TOL``; with the closed form strictly inside the box, nothing may be active.
"""

from __future__ import annotations

import hashlib
import subprocess
import sys

import numpy as np
import pytest
from conftest import random_q

import qpik
from qpik.bounds import JointBox
from qpik.controller import ACTIVE_TOL
from qpik.qp import weighted_qp
from qpik.robots import panda, paper_arm
from qpik.solvers import QP, make_solver

SOLVERS = qpik.available_solvers()
FAST = ["daqp", "osqp", "proxqp"]
VARIANTS = [(s, True) for s in SOLVERS] + [(s, False) for s in FAST if s in SOLVERS]
DAMPINGS = [1e-4, 1e-3, 1e-2, 1e-1, 1.0]  # [m]
OPTIMAL_TOL = 1e-6  # [rad/s] OPTIMAL ⇒ |v − dls_step| ≤ this (docs/design.md §4)
EXACT_TOL = 1e-9  # [rad/s] two exact KKT points of one QP (rounding of a ≤ 8-variable solve)
ROBOTS = {"paper_arm": paper_arm(), "panda": panda()}


def _state(robot: qpik.robots.DHChain, rng: np.random.Generator, lam: float, dt: float):  # type: ignore[no-untyped-def]
    """A random ``(J, u, z, box, v_dls)``: ``v_prev`` near the closed form, so that some joints'
    boxes hold it and others cut it off (by up to 1.2 ``a_max dt``)."""
    q = random_q(robot, rng, margin=0.05)
    _x, jac, _w, _g = robot.kinematics(q)
    u = rng.normal(size=3) * 10 ** rng.uniform(-3, 0)  # [m/s]
    z = rng.normal(size=robot.n) * 10 ** rng.uniform(-2, 0.5)  # [rad/s]
    v_dls = qpik.dls_step(jac, u, lam, z)
    lim = robot.limits
    spread = lim.a_max * dt * rng.uniform(-1.0, 1.0, robot.n) * rng.choice([0.5, 0.9, 1.2])
    v_prev = np.clip(v_dls + spread, -lim.v_max, lim.v_max)
    box = qpik.bounds.joint_box(q, v_prev, dt, lim)
    return jac, u, z, box, v_dls


def _active(x: np.ndarray, box: JointBox) -> np.ndarray:
    """The controller's active test on the clipped answer."""
    v = np.clip(x, box.lo, box.hi)
    return (v <= box.lo + ACTIVE_TOL) | (v >= box.hi - ACTIVE_TOL)


@pytest.mark.parametrize(("solver", "fast"), VARIANTS)
def test_optimal_means_the_closed_form(solver: str, fast: bool) -> None:
    rng = np.random.default_rng(sum(map(ord, solver)) + fast)
    s = make_solver(solver, fast=fast)
    n_optimal = n_bound = 0
    worst = 0.0
    for robot in ROBOTS.values():
        for lam in DAMPINGS:
            for dt in (1e-3, 4e-3, 1e-2):  # [s]
                jac, u, z, box, v_dls = _state(robot, rng, lam, dt)
                out = s.solve(weighted_qp(jac, u, z, lam, box))
                assert out.found and out.x is not None, (solver, lam, out.message)
                active = _active(out.x, box)
                inside = bool(np.all((v_dls > box.lo + ACTIVE_TOL) & (v_dls < box.hi - ACTIVE_TOL)))
                if inside:  # the closed form is feasible: it is the optimum, nothing is active
                    assert not active.any(), (solver, lam, np.flatnonzero(active))
                if not active.any():
                    n_optimal += 1
                    worst = max(worst, float(np.max(np.abs(out.x - v_dls))))
                else:
                    n_bound += 1
    assert worst <= OPTIMAL_TOL, f"{solver}: OPTIMAL answer {worst:.2e} rad/s from dls_step"
    assert n_optimal >= 8 and n_bound >= 8  # both kinds of steps were checked


def _pinned_qp() -> tuple[QP, np.ndarray, JointBox]:
    """Paper arm, λ = 0.01 m: the closed form leaves the box on joints 0 and 1 (below their lower
    edges), and the box is wide elsewhere. Returns the QP, the closed form and the box."""
    robot = ROBOTS["paper_arm"]
    q = np.array([0.2, 0.5, 0.4, -0.3, 0.6])  # [rad]
    _x, jac, _w, _g = robot.kinematics(q)
    u, z, lam = np.array([0.05, -0.02, 0.03]), np.zeros(5), 0.01  # [m/s], [rad/s], [m]
    v_dls = qpik.dls_step(jac, u, lam, z)
    lo, hi = v_dls - 1.0, v_dls + 1.0
    lo[:2], hi[:2] = v_dls[:2] + 0.4, v_dls[:2] + 0.9  # both outside by 0.4 rad/s
    box = JointBox.unbounded(5)
    box = JointBox(lo, hi, box.lo_source, box.hi_source, box.jerk_relaxed)
    return weighted_qp(jac, u, z, lam, box), v_dls, box


def _kkt_active_set(qp: QP, x: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Lower/upper active masks of ``x`` if it is a KKT point of the box QP (else AssertionError):
    the gradient ``P x + c`` vanishes on the free variables and pushes outward at the bounds
    (either way at a fixed variable, ``lb = ub``)."""
    grad = qp.P @ x + qp.c
    fixed = qp.lb == qp.ub
    at_lo, at_hi = (x <= qp.lb + tol) & ~fixed, (x >= qp.ub - tol) & ~fixed
    free = ~(at_lo | at_hi | fixed)
    scale = float(np.max(np.abs(qp.P) @ np.abs(x) + np.abs(qp.c)))
    assert np.all(np.abs(grad[free]) <= 1e-9 * scale)
    assert np.all(grad[at_lo] >= -1e-9 * scale) and np.all(grad[at_hi] <= 1e-9 * scale)
    return at_lo, at_hi


@pytest.mark.parametrize(("solver", "fast"), VARIANTS)
def test_a_step_pinned_at_two_bounds_is_not_optimal(solver: str, fast: bool) -> None:
    qp, v_dls, box = _pinned_qp()
    out = make_solver(solver, fast=fast).solve(qp)
    assert out.found and out.x is not None
    at_lo, at_hi = _kkt_active_set(qp, out.x, tol=1e-6)
    assert at_lo[:2].all() and not at_hi.any()  # pinned at the two lower edges (KKT point)
    assert np.max(np.abs(out.x - v_dls)) > 0.1  # [rad/s] far from the closed form
    active = _active(out.x, box)
    assert active[:2].all(), "a step pinned at two bounds must not pass the OPTIMAL test"
    np.testing.assert_array_equal(out.x[:2], box.lo[:2])  # exactly on them (polished)


@pytest.mark.parametrize(("solver", "fast"), VARIANTS)
def test_bound_active_answers_agree_with_an_active_set_solver(solver: str, fast: bool) -> None:
    """Differential: each solver's answer is the KKT point daqp (an exact active-set method)
    finds, on bound-active states at the extremes of the damping range."""
    rng = np.random.default_rng(7)
    s, ref = make_solver(solver, fast=fast), make_solver("daqp", fast=False)
    n_active = 0
    for robot in ROBOTS.values():
        for lam in (1e-4, 1.0):
            for _ in range(3):
                jac, u, z, box, _v = _state(robot, rng, lam, 4e-3)
                qp = weighted_qp(jac, u, z, lam, box)
                out, good = s.solve(qp), ref.solve(qp)
                assert out.found and good.found and out.x is not None and good.x is not None
                _kkt_active_set(qp, good.x, tol=1e-12)
                np.testing.assert_allclose(out.x, good.x, rtol=0.0, atol=EXACT_TOL)
                n_active += bool(_active(good.x, box).any())
    assert n_active >= 6


@pytest.mark.parametrize("solver", SOLVERS)
def test_fixed_variables_are_solved_not_refused(solver: str) -> None:
    """A joint box of zero width (``lo == hi``, 4.6 % of loop steps in closed loops) is a fixed
    variable: every solver returns it at that value and the rest at the optimum of the
    reduced problem (checked by its KKT conditions), wherever in the box it is fixed."""
    s = make_solver(solver, fast=False)
    rng = np.random.default_rng(3)
    for k in range(40):
        robot = ROBOTS["panda" if k % 2 else "paper_arm"]
        jac, u, z, box, _v = _state(robot, rng, 1e-2, 1e-3)
        lo, hi = box.lo.copy(), box.hi.copy()
        j = rng.integers(0, robot.n)
        lo[j] = hi[j] = (box.lo[j], box.hi[j], 0.5 * (box.lo[j] + box.hi[j]))[k % 3]
        qp = weighted_qp(
            jac, u, z, 1e-2, JointBox(lo, hi, box.lo_source, box.hi_source, box.jerk_relaxed)
        )
        out = s.solve(qp)
        assert out.found and out.x is not None, (k, out.message)
        assert out.x[j] == lo[j]
        _kkt_active_set(qp, out.x, tol=1e-12)


# ------------------------------------------------------------------ determinism (proxqp)
def _proxqp_loop(steps: int) -> np.ndarray:
    """A closed loop of the Panda on the proxqp fast path's solver (q ← q + v dt, the target
    switching every 50 steps); the commands (steps, 7) [rad/s]."""
    robot = ROBOTS["panda"]
    solver = make_solver("proxqp")
    rng = np.random.default_rng(0)
    q, v, dt = np.full(7, 0.3), np.zeros(7), 1e-3
    out = []
    for k in range(steps):
        if k % 50 == 0:
            target = robot.position(q) + rng.normal(size=3) * 0.1  # [m]
        x, jac = robot.position_and_jacobian(q)
        box = qpik.bounds.joint_box(q, v, dt, robot.limits)
        res = solver.solve(weighted_qp(jac, 20.0 * (target - x), np.zeros(7), 1e-3, box))
        assert res.found and res.polished and res.x is not None
        v = res.x
        q = q + v * dt
        out.append(v)
    return np.array(out)


_HASH_SCRIPT = (
    "import hashlib, sys; sys.path.insert(0, 'tests'); import test_solver_status as t; "
    "print(hashlib.sha256(t._proxqp_loop(100).tobytes()).hexdigest())"
)


def test_proxqp_answers_are_bitwise_deterministic() -> None:
    """proxqp's own iterates depend on memory alignment (its SIMD kernels), so two runs differ
    in the last bits; the polished answer depends only on the QP and its active set, so it is
    bitwise the same, in one process and across processes."""
    a, b = _proxqp_loop(100), _proxqp_loop(100)
    np.testing.assert_array_equal(a, b)
    here = hashlib.sha256(a.tobytes()).hexdigest()
    hashes = {
        subprocess.run(
            [sys.executable, "-c", _HASH_SCRIPT], capture_output=True, text=True, check=True
        ).stdout.strip()
        for _ in range(2)
    }
    assert hashes == {here}
