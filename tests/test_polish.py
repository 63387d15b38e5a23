"""polish: the exact KKT point of a small QP from a rough or wrong starting point."""

from __future__ import annotations

import numpy as np
import pytest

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
