"""An answer the polish cannot certify is replaced by daqp's exact answer of the same QP.

The QP is one step of a seeded certification episode (UR5 with ±2π joints, clarabel, weighted
position task plus the null-space term, dt = 10 ms, λ = 1e-4 m, near the limits): the curvature
in the task's null space is λ² = 1e-8, clarabel stopped 9e-6 rad/s inside an upper bound that
is active at the optimum, and the polish's active-set iteration cycled from that point. The
uncertified point then had no bound within the active tolerance and the step was labelled
OPTIMAL although the closed form lies outside the box.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import qpsolvers

from qpik.solvers import QP
from qpik.solvers.backends import finish

J = np.array([
    [0.6410128604364053, -0.22308773682186273, -0.142064378880043, -0.005001198371786166,
     0.020118603801883808, -4.336808689942018e-18],
    [0.25105960678137096, 0.4918483209182982, 0.31321365849098715, 0.011026294214040763,
     0.04760565050120693, 1.734723475976807e-17],
    [-0.0, 0.687475271177634, 0.3104475893725543, 0.1012669403623909, 0.06404868321378478,
     -1.734723475976807e-18],
])  # fmt: skip
U = np.array([0.01816200212926936, -0.0375833702292064, 0.053330620793431774])  # [m/s]
Z = np.array([-6.938893903907228e-17, -0.024180295258611723, 0.02500889777447457,
              -0.007508700235323873, -0.005523530543777766, -2.1015575976114332e-18])  # fmt: skip
LAM = 1e-4  # [m]
LO = np.array([-0.1035886, 0.60344199, -1.32087788, -0.62387966, -0.00848506, -0.1])
HI = np.array([0.0964114, 0.80344199, -1.12087788, -0.42387966, 0.19151494, 0.1])
#: clarabel's point: inside the box, 9e-6 below HI[2], but not the optimum
CLARABEL = np.array([
    0.0012815491543798972, 0.6458902959439563, -1.1208868542609838,
    -0.42416029927029036, 0.003545334608270071, 7.244658655727712e-17,
])  # fmt: skip


def _qp() -> QP:
    # the weighted IK QP, docs/design.md §4: ½‖J v − u‖² + ½ λ² ‖v − z‖²
    P = J.T @ J + LAM**2 * np.eye(6)
    c = -(J.T @ U + LAM**2 * Z)
    return QP(P, c, LO, HI)


def test_the_closed_form_is_outside_the_box() -> None:
    # so the optimum has a bound active, and OPTIMAL (no bound active) cannot be right
    v_cf = Z + J.T @ np.linalg.solve(J @ J.T + LAM**2 * np.eye(3), U - J @ Z)
    assert np.any((v_cf < LO) | (v_cf > HI))


def test_an_uncertified_point_is_replaced_by_the_exact_kkt_point() -> None:
    qp = _qp()
    out = finish(qp, CLARABEL)
    assert out.found and out.polished, out.message
    assert "daqp" in out.message
    x = out.x
    assert x is not None
    # KKT, checked here: inside the box, stationary in the free joints, and on an active
    # upper bound the gradient pushes up (a non-positive gradient component there)
    assert np.all(x >= LO) and np.all(x <= HI)
    grad = qp.P @ x + qp.c
    at_hi, at_lo = x == HI, x == LO
    free = ~(at_hi | at_lo)
    assert at_hi[2] and at_hi[3]  # the two bounds the optimum presses
    assert np.max(np.abs(grad[free])) < 1e-15
    assert np.all(grad[at_hi] <= 0.0) and np.all(grad[at_lo] >= 0.0)
    # and the answer of an independent active-set solver
    ref = qpsolvers.solve_qp(qp.P, qp.c, lb=LO, ub=HI, solver="quadprog")
    assert ref is not None
    np.testing.assert_allclose(x, ref, atol=1e-8)

    # the objective is lower than at clarabel's point
    def obj(v: np.ndarray) -> float:
        return float(0.5 * v @ qp.P @ v + qp.c @ v)

    assert obj(x) <= obj(CLARABEL)


@pytest.mark.parametrize("name", ["osqp", "proxqp"])
def test_the_compiled_adapters_replace_an_uncertified_point_too(
    name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The hot path's osqp and proxqp adapters on the same QP, solved loosely (1e-3) and with
    the box polish made to fail: the answer is the exact KKT point (quadprog's, independently),
    not the solver's loose point."""
    from qpik.engine import adapters
    from qpik.solvers import OsqpSolver, ProxqpSolver
    from qpik.solvers.backends import triu_csc_values

    qp = _qp()
    P, c = np.ascontiguousarray(qp.P), np.ascontiguousarray(qp.c)
    loose = {"eps_abs": 1e-3, "eps_rel": 1e-3}
    if name == "osqp":
        adapter: Any = adapters.Osqp(OsqpSolver(loose), 6, triu_csc_values(P))
    else:
        adapter = adapters.Proxqp(ProxqpSolver(loose), 6)
    monkeypatch.setattr(adapters.BoxPolish, "__call__", lambda self, *args: None)
    x = adapter.solve(P, c, LO.copy(), HI.copy())
    ref = qpsolvers.solve_qp(qp.P, qp.c, lb=LO, ub=HI, solver="quadprog")
    assert x is not None and ref is not None
    np.testing.assert_allclose(x, ref, atol=1e-8)
    assert x[2] == HI[2] and x[3] == HI[3]  # on the two active bounds exactly
