"""polish: the exact KKT point of a small QP from a rough or wrong starting point."""

from __future__ import annotations

import numpy as np
import pytest

from qpik.compiled import polish_kernels
from qpik.compiled.jit import plain_namespace
from qpik.engine.adapters import BoxPolish
from qpik.solvers import QP, make_solver, polish


def _random_qp(rng: np.random.Generator, n: int, rows: int, cond: float) -> QP:
    """A convex QP with eigenvalues from 1 down to ``1/cond``, a box around 0, and ``rows``
    two-sided rows of half-width 1e-9 through a feasible point (like the strict stage 2)."""
    basis = np.linalg.qr(rng.normal(size=(n, n)))[0]
    P = basis @ np.diag(np.geomspace(1.0, 1.0 / cond, n)) @ basis.T
    c = rng.normal(size=n)
    lb, ub = -rng.uniform(0.05, 0.5, n), rng.uniform(0.05, 0.5, n)
    if not rows:
        return QP(P, c, lb, ub)
    G = rng.normal(size=(rows, n))
    t = G @ rng.uniform(0.5 * lb, 0.5 * ub)
    return QP(P, c, lb, ub, G, t + 1e-9, t - 1e-9)


def _kkt_error(qp: QP, x: np.ndarray, y_box: np.ndarray, y_rows: np.ndarray) -> float:
    """Largest violation of stationarity, feasibility and complementarity (relative)."""
    G, h_lo, h_hi = qp.rows()
    scale = float(np.max(np.abs(qp.P) @ np.abs(x) + np.abs(qp.c)))
    stat = np.abs(qp.P @ x + qp.c + G.T @ y_rows + y_box) / scale
    feas = np.concatenate([qp.lb - x, x - qp.ub, h_lo - G @ x, G @ x - h_hi])
    comp = np.concatenate([
        np.abs(np.minimum(y_box, 0.0) * (x - qp.lb)),
        np.abs(np.maximum(y_box, 0.0) * (qp.ub - x)),
        np.abs(np.minimum(y_rows, 0.0) * (G @ x - h_lo)),
        np.abs(np.maximum(y_rows, 0.0) * (h_hi - G @ x)),
    ])  # fmt: skip
    return float(max(np.max(stat), np.max(feas, initial=0.0), np.max(comp, initial=0.0)))


@pytest.mark.parametrize("rows", [0, 3])
def test_polish_from_a_wrong_start_finds_the_kkt_point(rows: int) -> None:
    """From a point 1e-3 off (rows: 1e-7, a solver's accuracy; and, box only, from ``x = 0``),
    no multipliers given, on QPs with
    condition numbers up to 1e10 (qpik's strict stage 1 reaches ~1e8): the KKT conditions hold
    to 1e-12 (relative), and the answer equals daqp's (an exact active-set method) to 1e-8.
    (With rows, a start far from the optimum can end in a dependent working set: polish is a
    refinement, not a solver.)"""
    rng = np.random.default_rng(rows)
    daqp = make_solver("daqp")
    for k in range(20):
        qp = _random_qp(rng, 7, rows, cond=10.0 ** (2 + k % 9))
        ref = daqp.solve(qp)
        assert ref.found and ref.x is not None
        near = ref.x + rng.normal(size=7) * (1e-7 if rows else 1e-3)  # [units of x]
        starts = [near] + ([np.zeros(7)] if not rows else [])
        for start in starts:
            pol = polish(qp, start)
            assert pol.success, (k, pol.message)
            assert _kkt_error(qp, pol.x, pol.y_box, pol.y_rows) <= 1e-12
            np.testing.assert_allclose(pol.x, ref.x, rtol=0.0, atol=1e-8)
            at = pol.active
            np.testing.assert_array_equal(pol.x[at.lower], qp.lb[at.lower])
            np.testing.assert_array_equal(pol.x[at.upper], qp.ub[at.upper])


def test_polish_takes_plain_arrays_and_keeps_the_point_when_it_cannot_certify() -> None:
    P, c, lb, ub = np.eye(2), np.array([-2.0, 0.3]), -np.ones(2), np.ones(2)
    pol = polish((P, c, lb, ub), np.array([0.99, -0.31]))
    assert pol.success
    np.testing.assert_array_equal(pol.x, [1.0, -0.3])  # bound exact, interior -P⁻¹c exact
    assert pol.active.upper.tolist() == [True, False] and pol.y_box[0] == pytest.approx(1.0)
    # rows that cannot all hold (x1 = 0.5 and x1 = -0.5): nothing to certify, x kept
    h = np.array([0.5, -0.5])
    bad = QP(P, c, lb, ub, np.array([[1.0, 0.0], [1.0, 0.0]]), h, h)
    x = np.array([0.1, 0.2])
    pol = polish(bad, x)
    assert not pol.success and pol.message
    np.testing.assert_array_equal(pol.x, x)


def _degenerate_vertex_qp() -> tuple[QP, np.ndarray]:
    """A strict stage-2 QP met in a closed loop (the paper arm, the previous stage pressed into a
    vertex of the box; entries as the cascade built them, 1e-16 rounding included).

    Rows 1–4 are ``g_i·(y1, y2) ≤ 0`` with normals at about 86.5°, 224.7°, 352° and 101°, which
    positively span the plane, so they force ``y1 = y2 = 0``; row 0 is ``-0.02 ≤ y0 ≤ 0`` and
    the slab is ``|y0| ≤ 1.02e-6``. With ``P = I`` and ``c0 > 0`` the optimum is ``y0`` at its
    slab's lower end: ``y* = (-1.0190871107091107e-06, 0, 0)``. Nine constraints meet there in
    three variables.
    """
    G = np.array([
        [1.0, 1.3591460073482079e-16, 7.1534000386747781e-17],
        [-7.0643546762317296e-16, 6.1717049265175523e-02, 9.9809368589827274e-01],
        [2.1315173935610925e-16, -7.1127125152044357e-01, -7.0291763867507395e-01],
        [-3.0819417920511958e-17, 9.9017065499138979e-01, -1.3986448439086341e-01],
        [7.3597674380059128e-17, -1.9369686687048818e-01, 9.8106142711073718e-01],
    ])  # fmt: skip
    h_lo = np.array([
        -0.02000000000000002, -0.0785313904209904, -0.0291359116212621, -0.02310615955416985,
        -0.0236569345374512,
    ])  # fmt: skip
    slab, reach = 1.0190871107091107e-06, 1.0894427190999916
    c = np.array([0.35994197477265677, 0.12346932583337665, 0.511136211692974])
    lb, ub = np.array([-slab, -reach, -reach]), np.array([slab, reach, reach])
    return QP(np.eye(3), c, lb, ub, G, np.zeros(5), h_lo), np.array([-slab, 0.0, 0.0])


def test_polish_never_certifies_a_point_off_its_constraints_at_a_degenerate_vertex() -> None:
    """More active constraints than variables (an inconsistent working set can give a finite LU
    answer): the polish either certifies the true optimum or keeps the solver's point, and never
    returns a point outside the constraints."""
    qp, x_star = _degenerate_vertex_qp()
    G, h_lo, h_hi = qp.rows()
    for start in (x_star, x_star + np.array([0.0, 1e-9, -1e-9]), np.zeros(3)):
        out = polish(qp, start)
        if out.success:  # a certified point is feasible, and here the optimum
            assert np.all(G @ out.x <= h_hi + 1e-12) and np.all(G @ out.x >= h_lo - 1e-12)
            np.testing.assert_allclose(out.x, x_star, atol=1e-12)
        else:  # else the input point is kept
            np.testing.assert_array_equal(out.x, start)


@pytest.mark.parametrize("name", ["daqp", "proxqp", "osqp", "quadprog", "clarabel", "piqp"])
def test_every_solver_meets_the_degenerate_vertex_inside_its_constraints(name: str) -> None:
    qp, x_star = _degenerate_vertex_qp()
    out = make_solver(name, fast=True).solve(qp)
    assert out.found, out.message
    G, h_lo, h_hi = qp.rows()
    # the solvers' own accuracy (osqp, proxqp: 1e-5-ish absolute when left unpolished)
    assert np.all(G @ out.x <= h_hi + 1e-5) and np.all(G @ out.x >= h_lo - 1e-5)
    np.testing.assert_allclose(out.x, x_star, atol=1e-5)


# --------------------------------------------------------------- one source, run two ways
def _kernel_outputs(run, qp: QP, x: np.ndarray, y_box: np.ndarray, y_rows: np.ndarray):  # type: ignore[no-untyped-def]
    """Everything :func:`polish_kernel` returns, from the kernels ``run`` (compiled or plain)."""
    G, h_lo, h_hi = qp.rows()
    n, p = qp.n, G.shape[0]
    x_out, y_out = np.empty(n), np.empty(n + p)
    state, info = np.empty(n + p, dtype=np.int8), np.zeros(1, dtype=np.int64)
    code = run.polish_kernel(
        qp.P, qp.c, qp.lb, qp.ub, np.ascontiguousarray(G), h_lo, h_hi, x, y_box, y_rows,
        2 * (n + p) + 2, x_out, y_out, state, info,
    )  # fmt: skip
    return code, x_out, y_out, state, info


# (variables, rows): the box alone, rows of the strict stage 2, and as many rows as the
# variables allow, where the working sets grow dependent and the least-squares solve runs
SHAPES = [(7, 0), (7, 3), (5, 4), (3, 2)]


def test_compiled_and_plain_polish_agree_bit_for_bit() -> None:
    """The polish is one source run compiled and as plain Python. Both runs perform the same
    IEEE-754 operations in the same order (``+ − × ÷``, ``sqrt``, ``abs``, comparisons, each
    correctly rounded; numba compiles without fast-math, so it neither reassociates nor fuses),
    so every output is equal bit for bit: point, multipliers, working set, outcome, count."""
    if not polish_kernels.HAVE_NUMBA:
        pytest.skip("numba is not installed: only the plain run exists")
    least_squares = polish_kernels.plain_run().lstsq_min_norm
    solves = []

    def counted(*args):  # type: ignore[no-untyped-def]
        solves.append(args[2])
        return least_squares(*args)

    plain = plain_namespace([polish_kernels], {"lstsq_min_norm": counted})
    daqp = make_solver("daqp")
    rng = np.random.default_rng(14)
    compared = 0
    for n, rows in SHAPES:
        for k in range(6):
            qp = _random_qp(rng, n, rows, cond=10.0 ** (2 + k % 9))
            ref = daqp.solve(qp)
            assert ref.x is not None
            y_box, y_rows = ref.y_box, ref.y_rows
            assert y_box is not None and y_rows is not None
            for x, duals in (
                (ref.x + rng.normal(size=n) * 1e-7, (y_box, y_rows)),  # a solver's accuracy
                (np.zeros(n), (np.zeros(0), np.zeros(0))),  # far off, no multipliers
            ):
                a = _kernel_outputs(polish_kernels, qp, x, *duals)
                b = _kernel_outputs(plain, qp, x, *duals)
                assert a[0] == b[0]
                for got, want in zip(a[1:], b[1:], strict=True):
                    np.testing.assert_array_equal(got, want)
                compared += 1
    assert compared == 2 * 6 * len(SHAPES)
    assert len(solves) >= 10  # the singular systems' fallback ran (36 here) and was compared


def test_the_least_squares_fallback_is_the_minimum_norm_solution() -> None:
    """A singular KKT system (two equal rows, a zero column): the Jacobi SVD's solution is the
    pseudo-inverse's (numpy's SVD, an independent computation) to 1e-13, in both runs."""
    rng = np.random.default_rng(3)
    K = rng.normal(size=(5, 5))
    K[3] = K[1]  # rank 4 ...
    K[:, 4] = 0.0  # ... then 3, with the zero column's entry of the solution 0 at min norm
    r = K @ rng.normal(size=5)  # consistent right-hand side
    want = np.linalg.pinv(K) @ r
    for run in (polish_kernels, polish_kernels.plain_run()):
        U, V, w, s = np.empty((5, 5)), np.empty((5, 5)), np.empty(5), np.empty(5)
        run.lstsq_min_norm(K, r, 5, U, V, w, s)
        np.testing.assert_allclose(s, want, rtol=0.0, atol=1e-13 * np.abs(want).max())
        np.testing.assert_allclose(K @ s, r, rtol=0.0, atol=1e-13 * np.abs(r).max())


@pytest.mark.parametrize(("n", "rows"), SHAPES)
def test_the_polish_meets_the_kkt_conditions_from_rough_starts(n: int, rows: int) -> None:
    """From a solver's accuracy (with its multipliers, and without) and from its own point:
    the KKT conditions hold to 1e-13 relative (the KKT solve's rounding, ~ε·cond of the
    reduced system, relative to the gradient scale; measured ≤ 3e-14), the active bounds
    exactly, and the point is daqp's to 1e-8 (its accuracy, :data:`POLISHED_ACCURACY`)."""
    rng = np.random.default_rng(100 + 10 * n + rows)
    daqp = make_solver("daqp")
    for k in range(15):
        qp = _random_qp(rng, n, rows, cond=10.0 ** (2 + k % 9))
        ref = daqp.solve(qp)
        assert ref.x is not None
        for start, duals in (
            (ref.x + rng.normal(size=n) * 1e-7, {"y_box": ref.y_box, "y_rows": ref.y_rows}),
            (ref.x + rng.normal(size=n) * 1e-7, {}),
            (ref.x, {}),
        ):
            pol = polish(qp, start, **duals)
            assert pol.success, (k, pol.message)
            assert _kkt_error(qp, pol.x, pol.y_box, pol.y_rows) <= 1e-13
            np.testing.assert_allclose(pol.x, ref.x, rtol=0.0, atol=1e-8)
            at = pol.active
            np.testing.assert_array_equal(pol.x[at.lower], qp.lb[at.lower])
            np.testing.assert_array_equal(pol.x[at.upper], qp.ub[at.upper])


def test_the_adapters_polish_is_the_same_kernel_on_their_buffers() -> None:
    """The compiled osqp/proxqp adapters' polish (the box-only kernel, explicit signature, on
    the workspace buffers) gives bit for bit :func:`polish`'s point, or None where it fails."""
    rng = np.random.default_rng(7)
    polish_box = BoxPolish(7)
    for k in range(20):
        qp = _random_qp(rng, 7, 0, cond=10.0 ** (2 + k % 9))
        x = np.clip(rng.uniform(qp.lb, qp.ub) * 0.1 + (k % 2) * qp.ub, qp.lb, qp.ub)
        y = rng.normal(size=7) * (k % 3 == 0)  # rough multipliers, or zeros
        want = polish((qp.P, qp.c, qp.lb, qp.ub), x, y_box=y)
        got = polish_box(qp.P, qp.c, qp.lb, qp.ub, x, y)
        if want.success:
            assert got is not None
            np.testing.assert_array_equal(got, want.x)
        else:
            assert got is None


def test_a_one_sided_row_of_the_wrong_sign_is_freed_in_the_first_attempt() -> None:
    """``min ½|x|²`` with ``x₀ ≤ 0.5`` from a start on the row: the guess puts the row in the
    working set, its multiplier ``−0.5`` has the wrong sign, and freeing it gives ``x = 0``:
    two KKT solves (its other side, ``−inf``, is not a side to move to)."""
    qp = QP(np.eye(2), np.zeros(2), -np.ones(2), np.ones(2), np.array([[1.0, 0.0]]), np.ones(1) / 2)
    pol = polish(qp, np.array([0.5, 0.0]))
    assert pol.success and pol.iterations == 2
    np.testing.assert_array_equal(pol.x, [0.0, 0.0])
    assert not pol.active.any()
