r"""Relaxable rows (collision rows) met with the smallest violation the joint box allows.

The rows of a limit with ``relaxable = True`` (:class:`~qpik.limits.CollisionLimit`) rank above
every task, and the joint box above them. Before the step's QP, :func:`relax_rows` checks
whether the box and the rows leave a point: at once if the box point nearest 0 (``v_c``, the
hardest braking) meets every row; otherwise by the phase-1 QP

.. math:: \min_{v, s}\ \tfrac12\|s\|^2 + \tfrac12\delta\|v - v_c\|^2 \quad\text{s.t.}\quad
   G_R v - s \le h_R,\ \ h_{lo,F} \le G_F v \le h_F,\ \ v \in \text{box},\ \ s \ge 0,

(``R`` the relaxable rows, ``F`` the fixed ones, ``δ =`` :data:`REGULARIZATION`), solved with
daqp. Rows with ``s_i > τ`` become ``G_i v ≤ max(h_i + s_i, G_i v) + τ`` (``τ =``
:data:`MARGIN`, ``v`` the phase-1 point); the QP then always has a point (the phase-1 ``v``),
and serves the tasks among the least-violating commands. That point may leave the QP only a
sliver of width ``τ/‖G_i‖``, which the solver can call empty: the step's fallback is then
``v`` itself (``FALLBACK``). The box is never relaxed. If the phase-1 QP fails, each relaxable
row is relaxed on its own to the least it can be inside the box,
``h_i ← max(h_i, min_{v ∈ box} G_i v + τ)``, and the message says so. The step reports the
largest ``s_i`` (status ``RELAXED``) when it exceeds :data:`REPORT_TOL` (smaller slacks come
from the regularisation ``δ``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..bounds import JointBox
from ..solvers import QP, QPSolver

REGULARIZATION = 1e-6  # δ: ties between least-violating points go to the braking point v_c
MARGIN = 1e-6  # τ [row units]: room left over the phase-1 violation for the QP's tolerances
REPORT_TOL = 1e-6  # [row units]: a smaller slack is the regularisation's, not reported
_S_MAX = 1e9  # upper bound of a slack (daqp takes finite bounds)


@dataclass(frozen=True)
class Relaxed:
    """The rows after relaxation: ``h`` (p,), the largest slack ``amount`` [row units], the
    number of rows relaxed, a point ``v_safe`` (n,) inside the box meeting the relaxed rows,
    and a message (empty when nothing was relaxed)."""

    h: np.ndarray
    amount: float
    count: int
    v_safe: np.ndarray
    message: str


def _meets(G: np.ndarray, h: np.ndarray, lo: np.ndarray | None, v: np.ndarray) -> bool:
    gv = G @ v
    return bool(np.all(gv <= h + MARGIN) and (lo is None or np.all(gv >= lo - MARGIN)))


def relax_rows(
    G: np.ndarray,
    h: np.ndarray,
    h_lo: np.ndarray | None,
    relaxable: np.ndarray,
    box: JointBox,
    solver: QPSolver,
) -> Relaxed:
    """The relaxation of the rows ``h_lo ≤ G v ≤ h`` (module doc); ``relaxable`` (p,) bools."""
    n = G.shape[1]
    v_c = box.clip(np.zeros(n))
    if _meets(G, h, h_lo, v_c):
        return Relaxed(h, 0.0, 0, v_c, "")
    idx = np.flatnonzero(relaxable)
    m = idx.shape[0]
    p_mat = np.diag(np.concatenate([np.full(n, REGULARIZATION), np.ones(m)]))
    c = np.concatenate([-REGULARIZATION * v_c, np.zeros(m)])
    g_ext = np.zeros((G.shape[0], n + m))
    g_ext[:, :n] = G
    g_ext[idx, n + np.arange(m)] = -1.0
    lb = np.concatenate([box.lo, np.zeros(m)])
    ub = np.concatenate([box.hi, np.full(m, _S_MAX)])
    try:
        out = solver.solve(QP(p_mat, c, lb, ub, g_ext, h, h_lo))
        x = None if not out.found or out.x is None else np.asarray(out.x, dtype=float)
    except Exception:  # a solver fault: the per-row relaxation below
        solver.reset()
        x = None
    if x is not None and np.all(np.isfinite(x)):
        v = box.clip(x[:n])
        s = np.zeros(G.shape[0])
        s[idx] = np.maximum(x[n:], 0.0)
        new_h = h.copy()
        over = s > MARGIN
        new_h[over] = np.maximum(h[over] + s[over], (G @ v)[over]) + MARGIN
        if _meets(G, new_h, h_lo, v):
            count = int((s > REPORT_TOL).sum())
            amount = float(s.max(initial=0.0)) if count else 0.0
            msg = f"{count} relaxable row(s) relaxed by up to {amount:.3g} to fit the joint box"
            return Relaxed(new_h, amount, count, v, msg if count else "")
    # per-row: the least each row can be inside the box, on its own
    reach = np.where(G > 0.0, G * box.lo, G * box.hi).sum(axis=1)
    new_h = h.copy()
    new_h[idx] = np.maximum(h[idx], reach[idx] + MARGIN)
    changed = new_h > h
    amount = float(np.max(new_h - h, initial=0.0))
    msg = (
        f"phase-1 QP failed; {int(changed.sum())} relaxable row(s) relaxed one by one by up to "
        f"{amount:.3g}"
    )
    return Relaxed(new_h, amount, int(changed.sum()), v_c, msg)
