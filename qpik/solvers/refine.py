r"""Polishing a solver's point onto its active set: the exact KKT point of the QP.

Iterative solvers (osqp, proxqp) and interior-point solvers (clarabel, piqp) stop at a point
that is optimal to their tolerances: a bound that is active at the optimum may be missed by
``1e-8`` (the point sits just inside the box), and in the directions where the curvature of
qpik's IK QP is ``λ²/κ`` (``1e-8`` at ``λ = 10⁻⁴`` m) the point may be off by ``1e-5``.
Polishing removes both: from the solver's point (and its multipliers, when it gives them) it
guesses the active set :math:`\mathcal A`, solves the equality-constrained QP

.. math::

    \min_x \tfrac12 x^T P x + c^T x \quad\text{s.t.}\quad
    x_i = b_i\ (i \in \mathcal A_{box}),\qquad G_j x = h_j\ (j \in \mathcal A_{rows})

exactly (one dense KKT solve; the QPs here have ≤ ~10 variables), and checks the KKT
conditions of the full QP: primal feasibility of every constraint not in :math:`\mathcal A`
and the signs of the multipliers of those in it (stationarity
``P x + c + Gᵀ y_rows + y_box = 0`` holds by construction). A wrong guess is corrected one
constraint at a time, as a primal–dual active-set method would (add the most violated
constraint, else free the one whose multiplier has the most wrong sign, or move it to its other
side when both sides are finite and closer than :data:`GUESS_TOL`; a constraint dependent on
the working set with another value is skipped). A working set seen twice, or too many changes,
ends an attempt; the polish then restarts from a tighter guess (bounds hit to 1e-9) and from
the empty working set, and if those fail too, the solver's own point is kept.

A polished point lies *exactly* on its active bounds (``x_i == lb_i``) and, with no bound
active, is ``x = −P⁻¹c`` to rounding: with qpik's weighted QP that is the closed form
``dls_step`` (``docs/design.md`` §4). The answer depends only on the QP and the active set,
not on the solver's iterations, so two runs that identify the same active set give bitwise
the same point.

Tolerances (relative, see :data:`FEASIBILITY_TOL` and :data:`DUAL_TOL`) are rounding-level:
a multiplier of magnitude below ``DUAL_TOL`` times the gradient scale counts as zero.

The method is written once, in :mod:`qpik.compiled.polish_kernels`: compiled when numba is
installed (the ``qpik[fast]`` extra), plain Python otherwise; the two runs give the same bits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..compiled import polish_kernels as _pk
from ..compiled.polish_kernels import (
    DUAL_TOL,
    FEASIBILITY_TOL,
    FIXED,
    GUESS_TOL,
    LOWER,
    MESSAGES,
    POLISHED,
    UPPER,
    WORKING_SET_TOL,
)
from .problem import QP, ActiveSet

__all__ = [
    "DUAL_TOL",
    "FEASIBILITY_TOL",
    "GUESS_TOL",
    "WORKING_SET_TOL",
    "Polished",
    "as_qp",
    "polish",
]


@dataclass(frozen=True)
class Polished:
    """Result of :func:`polish`.

    Attributes
    ----------
    x : (n,) array
        The polished point if ``success``, else the input point unchanged.
    success : bool
        ``x`` satisfies the KKT conditions of the QP to rounding.
    active : ActiveSet
        The certified active set (the first attempt's last working set when not ``success``).
    y_box : (n,) array
        Bound multipliers (``> 0`` at ``ub``, ``< 0`` at ``lb``); zeros when not ``success``.
    y_rows : (p,) array
        Row multipliers (``> 0`` at ``h``, ``< 0`` at ``h_lo``); zeros when not ``success``.
    iterations : int
        KKT solves made.
    message : str
        Why the polish failed (empty on success).
    """

    x: np.ndarray
    success: bool
    active: ActiveSet
    y_box: np.ndarray
    y_rows: np.ndarray
    iterations: int
    message: str = ""


def as_qp(problem: QP | tuple[np.ndarray, ...]) -> QP:
    """A :class:`QP` from a QP or from the arrays ``(P, c, lb, ub[, G, h[, h_lo]])``."""
    if isinstance(problem, QP):
        return problem
    return QP(*(None if a is None else np.asarray(a, dtype=float) for a in problem))


_NONE = np.zeros(0)


def polish(
    problem: QP | tuple[np.ndarray, ...],
    x: np.ndarray,
    *,
    y_box: np.ndarray | None = None,
    y_rows: np.ndarray | None = None,
    max_iter: int | None = None,
) -> Polished:
    """The exact KKT point of ``problem`` on the active set guessed from ``x`` (module doc).

    Parameters
    ----------
    problem : QP or tuple
        The QP, or its arrays ``(P, c, lb, ub)`` (box only) or ``(P, c, lb, ub, G, h, h_lo)``.
    x : (n,) array
        The solver's point.
    y_box, y_rows : (n,) and (p,) arrays, optional
        The solver's multipliers (qpsolvers' signs: ``> 0`` at an upper bound); they extend the
        initial guess to bounds the point misses by more than :data:`GUESS_TOL`.
    max_iter : int, optional
        Largest number of KKT solves per attempt; default ``2 (n + p) + 2``.

    Returns
    -------
    Polished
    """
    qp = as_qp(problem)
    G, h_lo, h_hi = qp.rows()
    n, p = qp.n, G.shape[0]
    limit = 2 * (n + p) + 2 if max_iter is None else int(max_iter)
    x = np.asarray(x, dtype=float)
    x_out, y_out = np.empty(n), np.empty(n + p)
    state, info = np.empty(n + p, dtype=np.int8), np.zeros(1, dtype=np.int64)
    code = _pk.polish_runner()(
        *map(_arg, (qp.P, qp.c, qp.lb, qp.ub, G, h_lo, h_hi, x)),
        _duals(y_box, n), _duals(y_rows, p), limit, x_out, y_out, state, info,
    )  # fmt: skip
    active = _active_set(state, n)
    if code != POLISHED:
        why = MESSAGES[code].format(limit=limit)
        return Polished(x, False, active, np.zeros(n), np.zeros(p), int(info[0]), why)
    return Polished(x_out, True, active, y_out[:n], y_out[n:], int(info[0]))


def _arg(a: np.ndarray) -> np.ndarray:
    """``a`` as the kernel takes it: C-contiguous, writeable float64 (one compiled version)."""
    a = np.ascontiguousarray(a, dtype=float)
    return a if a.flags.writeable else a.copy()


def _duals(y: np.ndarray | None, size: int) -> np.ndarray:
    """``y`` as a float vector if it has ``size`` entries, else the empty vector (not used)."""
    if y is None or np.shape(y) != (size,):
        return _NONE
    return _arg(y)


def _active_set(state: np.ndarray, n: int) -> ActiveSet:
    """The :class:`ActiveSet` of the kernel's working set (bounds ``[:n]``, rows ``[n:]``)."""
    fixed = state == FIXED
    lower, upper = (state == LOWER) | fixed, (state == UPPER) | fixed
    return ActiveSet(lower[:n], upper[:n], lower[n:], upper[n:])
