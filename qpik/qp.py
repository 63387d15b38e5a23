r"""Building the damped task-priority QP of one control step (``docs/design.md`` §4, §10).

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

Levels (:mod:`qpik.hierarchy`): the tasks of one level are stacked into weighted rows
:math:`A = W^{1/2} J`, :math:`b = W^{1/2} u` (:func:`stack_level`), so that a level is the
weighted form with ``J → A``, ``u → b``, ``W = I``. A lower level keeps the levels above by solving
for ``y`` in :math:`v = \bar v + N y`, ``N`` the directions they leave free (:func:`keep_levels`,
:func:`level_qp`).

Assembly: ``P`` and ``c`` of every form here (a level, a lower stage in ``y``, task scaling)
come from one kernel, :func:`qpik.compiled.qp_kernels.weighted_qp_kernel` (run plain or
compiled through :func:`~qpik.compiled.qp_kernels.weighted_qp_matrices`), the same code the
compiled hot path runs.

Scaling: the objective is divided by :math:`\kappa = \|J\|_F^2 + \lambda^2` [m²], which leaves the
minimiser unchanged and brings the curvature to :math:`O(1)` (the paper arm's raw curvature in the
redundant directions is :math:`\lambda^2 \approx 10^{-4}\,\text{m}^2`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from .bounds import JointBox
from .compiled import strict_kernels
from .compiled.qp_kernels import weighted_qp_matrices
from .compiled.strict_kernels import FIXED_ROW_TOL as FIXED_ROW_TOL
from .compiled.task_rows import root_times
from .solvers import QP
from .tasks.base import TaskRows, weight_sqrt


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
    p, c = weighted_qp_matrices(
        J, u, z, damping, W=W, u_scalable=u_scalable, scale_weight=scale_weight
    )
    lb, ub = box.lo, box.hi
    if u_scalable is not None:
        lb = np.append(lb, 0.0)
        ub = np.append(ub, 1.0)
        if G is not None:
            G = np.hstack([G, np.zeros((G.shape[0], 1))])
    return QP(p, c, lb, ub, G, h)


@dataclass(frozen=True)
class LevelRows:
    """The stacked rows of one priority level, ``A v ≈ b + s b_s``.

    Attributes
    ----------
    A : (m, n) array
        Weighted Jacobian rows ``W^{1/2} J`` (or ``J`` when ``W`` is given separately).
    b : (m,) array
        Weighted command ``W^{1/2} u``.
    scalable : (m,) array, optional
        Weighted scalable feed-forward ``W^{1/2} u_s``.
    W : (m, m) array, optional
        A weight not folded into ``A`` and ``b`` (the ``u`` form's ``W`` keyword).
    """

    A: np.ndarray
    b: np.ndarray
    scalable: np.ndarray | None = None
    W: np.ndarray | None = None

    @property
    def kept(self) -> np.ndarray:
        """The rows whose values lower levels keep: ``W^{1/2} A`` (``A`` when ``W`` is None)."""
        return self.A if self.W is None else weight_sqrt(self.W) @ self.A


def stack_level(rows: Sequence[TaskRows]) -> LevelRows:
    """One level's rows ``A = [W_t^{1/2} J_t]``, ``b = [W_t^{1/2} u_t]`` stacked by task."""
    blocks, cmds, scal = [], [], []
    any_scalable = any(r.scalable is not None for r in rows)
    for r in rows:
        s = weight_sqrt(r.weight)
        if s.ndim == 1:
            blocks.append(s[:, None] * r.jacobian)
            cmds.append(s * r.velocity)
            if any_scalable:
                scal.append(np.zeros_like(s) if r.scalable is None else s * r.scalable)
        else:  # the products summed as the compiled step sums them (root_times)
            blocks.append(root_times(s, r.jacobian))
            cmds.append(root_times(s, r.velocity))
            if any_scalable:
                scal.append(
                    np.zeros(s.shape[0]) if r.scalable is None else root_times(s, r.scalable)
                )
    if len(rows) == 1:  # one task: its rows as they are (vstack would copy them again)
        return LevelRows(blocks[0], cmds[0], scal[0] if any_scalable else None)
    return LevelRows(
        np.vstack(blocks), np.concatenate(cmds), np.concatenate(scal) if any_scalable else None
    )


@dataclass(frozen=True)
class Subspace:
    r"""The velocities that keep every level above: :math:`v = \bar v + N y`, ``|y| ≤ w``.

    Attributes
    ----------
    center : (n,) array
        :math:`\bar v`, the previous stage's solution [rad/s].
    N : (n, d) array
        Orthonormal basis of the directions not fixed (``d = 0``: none).
    half_width : (d,) array
        ``w``: how far ``y`` may go along each [rad/s], ``inf`` for a free direction.
    """

    center: np.ndarray
    N: np.ndarray
    half_width: np.ndarray

    @property
    def pinned(self) -> bool:
        """No direction is left: the stage has nothing to optimise."""
        return self.N.shape[1] == 0

    def lift(self, y: np.ndarray) -> np.ndarray:
        """``v̄ + N y`` (n,) [rad/s] (:func:`~qpik.compiled.strict_kernels.lift_kernel`)."""
        v = np.empty(self.center.shape[0])
        strict_kernels.kernels().lift_kernel(_vec(self.center), _vec(self.N), _vec(y), v)
        return v


def keep_levels(
    blocks: Sequence[np.ndarray],
    center: np.ndarray,
    box: JointBox,
    *,
    task_tol: float,
    min_width: float,
) -> Subspace:
    r"""The velocities through ``center`` that keep the stacked upper rows ``A`` at their values.

    With :math:`A = [A_1; \dots; A_{k-1}] = U \Sigma V^T` (full ``V``) and the range
    :math:`s_j = |V_j|^T (v_{hi} - v_{lo})` of direction ``j`` over the box, direction ``j``
    may move by :math:`|V_j^T (v - \bar v)| \le \tau / \sigma_j` (``task_tol`` :math:`\tau`
    [row units]: the upper rows change by at most ``τ`` along it). It is

    * free when :math:`\tau/\sigma_j \ge s_j` (a lost rank, :math:`\sigma_j \to 0`);
    * a slab of half-width :math:`\tau/\sigma_j` when that is at least ``min_width`` [rad/s]
      (a weak direction near a singularity: wide enough for any solver's accuracy);
    * fixed otherwise, :math:`A v = A \bar v` exactly along it (eliminated from the stage).

    Each upper level moves by at most :math:`\sqrt{d}\,\tau`, and the stages stay well-posed
    when the upper levels lose rank. The rule is
    :func:`qpik.compiled.strict_kernels.keep_kernel`.
    """
    a = np.ascontiguousarray(np.vstack(blocks), dtype=float)
    n = a.shape[1]
    N, width = np.empty((n, n)), np.empty(n)
    d = strict_kernels.kernels().keep_kernel(
        a, _vec(box.lo), _vec(box.hi), float(task_tol), float(min_width), N, width
    )
    return Subspace(np.asarray(center, dtype=float), N[:, :d], width[:d])


def level_qp(
    rows: LevelRows,
    z: np.ndarray,
    regularization: float,
    box: JointBox,
    *,
    keep: Subspace | None = None,
    G: np.ndarray | None = None,
    h: np.ndarray | None = None,
    h_lo: np.ndarray | None = None,
    scalable: bool = False,
    scale_weight: float = 1e-5,
) -> QP:
    r"""One stage: :math:`\tfrac12\|A v - b\|^2_W + \tfrac12 \varepsilon^2 \|v - z\|^2`
    (the weighted form with ``λ = ε``) under the box and the limit rows ``h_lo ≤ G v ≤ h``.

    Without ``keep`` the variable is ``v`` (with ``scalable``, plus the task-scaling variable of
    :func:`weighted_qp`). With ``keep`` it is ``y``, ``v = v̄ + N y`` (:func:`keep_levels`):
    :math:`\tfrac12\|A N y - (b - A\bar v)\|^2 + \tfrac12\varepsilon^2\|y - N^T(z - \bar v)\|^2`
    (``NᵀN = I``) under the rows :math:`v_{lo} - \bar v \le N y \le v_{hi} - \bar v` and
    :math:`G N y \le h - G \bar v`; ``y = 0`` is feasible. Rows ``y`` cannot move
    (entries ``≤`` :data:`FIXED_ROW_TOL`) are dropped. Its box is ``|y| ≤ keep.half_width``,
    capped at :math:`2\|v_{hi} - v_{lo}\| + 1`, which cannot bind (``‖y‖ = ‖v − v̄‖``).
    ``A N`` and the rows in ``y`` are :func:`~qpik.compiled.strict_kernels.project_kernel` and
    :func:`~qpik.compiled.strict_kernels.stage_rows_kernel`.
    """
    if keep is None:
        qp = weighted_qp(
            rows.A, rows.b, z, regularization, box, W=rows.W, G=G, h=h,
            u_scalable=rows.scalable if scalable else None, scale_weight=scale_weight,
        )  # fmt: skip
        return qp if h_lo is None else replace(qp, h_lo=h_lo)
    k = strict_kernels.kernels()
    vbar, basis = _vec(keep.center), np.ascontiguousarray(keep.N, dtype=float)
    n, d = basis.shape
    A = np.ascontiguousarray(rows.A, dtype=float)
    a, r, zy = np.empty((A.shape[0], d)), np.empty(A.shape[0]), np.empty(d)
    k.project_kernel(A, _vec(rows.b), basis, vbar, _vec(z), a, r, zy)
    p, c = weighted_qp_matrices(a, r, zy, regularization, W=rows.W)
    g = np.zeros((0, n)) if G is None or h is None else np.ascontiguousarray(G, dtype=float)
    hu = np.zeros(0) if G is None or h is None else _vec(h)
    hl = np.zeros(0) if h_lo is None or G is None else _vec(h_lo)
    size = n + g.shape[0]
    g_rows, hi_rows, lo_rows = np.empty((size, d)), np.empty(size), np.empty(size)
    y_lo, y_hi = np.empty(d), np.empty(d)
    live = k.stage_rows_kernel(
        basis, d, _vec(keep.half_width), vbar, _vec(box.lo), _vec(box.hi), g, hu, hl,
        g_rows, hi_rows, lo_rows, y_lo, y_hi,
    )  # fmt: skip
    return QP(p, c, y_lo, y_hi, g_rows[:live], hi_rows[:live], lo_rows[:live])


def _vec(x: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=float)
