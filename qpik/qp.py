r"""Building the damped task-priority QP of one control step (docs/design.md §4).

Build and solve are separate: the functions here return a :class:`~qpik.solvers.QP` that tests
can inspect without a solver.

Weighted form, decision variable ``v`` [rad/s]:

.. math::

    \min_v\ \tfrac12\|J v - u\|_W^2 + \tfrac12\lambda^2\|v - z\|^2
    \quad\text{s.t.}\quad v_{lo} \le v \le v_{hi},\ G v \le h,

i.e. :math:`P = J^T W J + \lambda^2 I`, :math:`c = -J^T W u - \lambda^2 z`. With no bound active
its solution is exactly ``dls_step(J, u, λ, z)`` for ``W = I``.

Task scaling (optional ``u_s``): a variable :math:`s \in [0, 1]` multiplies a feed-forward part of
the command, :math:`\tfrac12\|J v - u - s\,u_s\|_W^2 + \tfrac12\mu\|u_s\|^2 (1 - s)^2`; when the
box saturates the commanded motion keeps its direction and slows down.

Scaling: the objective is divided by :math:`\kappa = \|J\|_F^2 + \lambda^2` [m²], which leaves the
minimiser unchanged and brings the curvature to :math:`O(1)` (the paper arm's raw curvature in the
redundant directions is :math:`\lambda^2 \approx 10^{-4}\,\text{m}^2`).
"""

from __future__ import annotations

import numpy as np

from .bounds import JointBox
from .solvers import QP


def objective_scale(J: np.ndarray, damping: float) -> float:
    """Normalisation ``κ = ‖J‖_F² + λ²`` [m²] of the objective (1 when both vanish: ``J = 0``,
    ``λ = 0``, e.g. a chain of zero-length links, where the objective is identically 0)."""
    kappa = float(np.sum(J * J) + damping * damping)
    return kappa if kappa > 0.0 else 1.0


def weighted_qp(
    J: np.ndarray,
    u: np.ndarray,
    z: np.ndarray,
    damping: float,
    box: JointBox,
    *,
    W: np.ndarray | None = None,
    G: np.ndarray | None = None,
    h: np.ndarray | None = None,
    u_scalable: np.ndarray | None = None,
    scale_weight: float = 1e-5,
) -> QP:
    """The weighted-form QP (scaled): variables ``v`` (n,), plus ``s`` if ``u_scalable`` is set."""
    n = J.shape[1]
    jw = J.T if W is None else J.T @ W
    lam2 = damping * damping
    kappa = objective_scale(J, damping)
    p = jw @ J
    p[np.diag_indices(n)] += lam2
    c = -(jw @ u) - lam2 * z
    lb, ub = box.lo, box.hi
    if u_scalable is not None:
        wus = u_scalable if W is None else W @ u_scalable
        mu = scale_weight * float(u_scalable @ u_scalable)
        p_aug = np.empty((n + 1, n + 1))
        p_aug[:n, :n] = p
        p_aug[:n, n] = p_aug[n, :n] = -(jw @ u_scalable)
        p_aug[n, n] = float(u_scalable @ wus) + mu
        c = np.append(c, float(u @ wus) - mu)
        p = p_aug
        lb = np.append(lb, 0.0)
        ub = np.append(ub, 1.0)
        if G is not None:
            G = np.hstack([G, np.zeros((G.shape[0], 1))])
    return QP(p / kappa, c / kappa, lb, ub, G, h)


def strict_stage1_qp(
    J: np.ndarray,
    u: np.ndarray,
    box: JointBox,
    regularization: float,
    **kwargs: object,
) -> QP:
    """Stage 1 of the strict form: the task alone, ``½‖Jv − u‖² + ½ε²‖v‖²``, under the bounds."""
    return weighted_qp(J, u, np.zeros(J.shape[1]), regularization, box, **kwargs)  # type: ignore[arg-type]


def strict_stage2_qp(
    J: np.ndarray,
    task_velocity: np.ndarray,
    z: np.ndarray,
    box: JointBox,
    *,
    tolerance: float,
    G: np.ndarray | None = None,
    h: np.ndarray | None = None,
) -> QP:
    r"""Stage 2: :math:`\min \tfrac12\|v - z\|^2` keeping :math:`|J v - J v_1| \le \delta`.

    ``task_velocity`` is stage 1's achieved :math:`J v_1` [m/s]; ``tolerance`` is
    :math:`\delta` [m/s]; the rows are two-sided, ``J v_1 − δ ≤ J v ≤ J v_1 + δ``, which stays
    well-posed when ``J`` loses rank.
    """
    n = J.shape[1]
    rows, hi, lo = [J], [task_velocity + tolerance], [task_velocity - tolerance]
    if G is not None and h is not None:
        rows.append(G)
        hi.append(h)
        lo.append(np.full(G.shape[0], -np.inf))
    return QP(
        np.eye(n),
        -z.astype(float),
        box.lo,
        box.hi,
        np.vstack(rows),
        np.concatenate(hi),
        np.concatenate(lo),
    )
