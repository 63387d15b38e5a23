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
constraint, else drop the multiplier of the most wrong sign; a constraint dependent on the
working set with another value is skipped). A working set seen twice, or too many changes,
ends an attempt; the polish then restarts from a tighter guess (bounds hit to 1e-9) and from
the empty working set, and if those fail too, the solver's own point is kept.

A polished point lies *exactly* on its active bounds (``x_i == lb_i``) and, with no bound
active, is ``x = −P⁻¹c`` to rounding: with qpik's weighted QP that is the closed form
``dls_step`` (``docs/design.md`` §4). The answer depends only on the QP and the active set,
not on the solver's iterations, so two runs that identify the same active set give bitwise
the same point.

Tolerances (relative, see :data:`FEASIBILITY_TOL` and :data:`DUAL_TOL`) are rounding-level:
a multiplier of magnitude below ``DUAL_TOL`` times the gradient scale counts as zero.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .problem import QP, ActiveSet

#: a constraint outside the active set may be violated by this, times ``max(1, |bound|)``
FEASIBILITY_TOL = 1e-11
#: a multiplier of the wrong sign up to this, times the gradient scale ``max |P||x| + |c|``,
#: counts as zero (rounding of the KKT solve)
DUAL_TOL = 1e-13
#: a working-set equality, or any constraint at the polished point, may be off by this, times
#: ``max(1, |G||x|, |h|)`` (the rounding of a KKT solve; an inconsistent set is far off)
WORKING_SET_TOL = 1e-9
#: initial guess: a constraint within this distance, times ``max(1, |bound|)``, is active
GUESS_TOL = 1e-6
_FREE, _LOWER, _UPPER, _FIXED = 0, -1, 1, 2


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
        The certified active set (the initial guess when not ``success``).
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
        Largest number of KKT solves; default ``2 (n + p) + 2``.

    Returns
    -------
    Polished
    """
    qp = as_qp(problem)
    x = np.asarray(x, dtype=float)
    G, h_lo, h_hi = qp.rows()
    n, p = qp.n, G.shape[0]
    limit = 2 * (n + p) + 2 if max_iter is None else max_iter
    first: Polished | None = None
    for tol, use_duals in ((GUESS_TOL, True), (1e-9, False), (-1.0, False)):
        box = _guess(x, qp.lb, qp.ub, y_box if use_duals else None, tol)
        rows = _guess(G @ x, h_lo, h_hi, y_rows if use_duals else None, tol)
        result = _active_set_method(qp, G, h_lo, h_hi, x, box, rows, limit)
        if result.success:
            return result
        first = first or result
    assert first is not None
    return first


def _active_set_method(
    qp: QP,
    G: np.ndarray,
    h_lo: np.ndarray,
    h_hi: np.ndarray,
    x: np.ndarray,
    box: np.ndarray,
    rows: np.ndarray,
    limit: int,
) -> Polished:
    """Correct the working set ``(box, rows)`` until the KKT point is found (module doc).

    A constraint whose addition makes the equality system inconsistent (dependent on the
    working set with another value) is put back and not tried again.
    """
    seen: set[bytes] = set()
    blocked: set[tuple[int, int]] = set()
    last = None
    sol = None
    for it in range(1, limit + 1):
        key = box.tobytes() + rows.tobytes()
        if key in seen:
            return _failed(x, box, rows, it - 1, "the active set cycles")
        seen.add(key)
        new = _eqp(qp, G, h_lo, h_hi, box, rows)
        if new is None:
            if last is None or sol is None:
                return _failed(x, box, rows, it, "the KKT system has no solution")
            (state, which, i), last = last, None
            state[i] = _FREE
            blocked.add((which, i))
            seen.discard(key)
        else:
            sol = new
        xk, yb, yr = sol
        added = _add_violated(qp, G, h_lo, h_hi, xk, box, rows, blocked)
        if added is not None:
            last = added
            continue
        last = None
        if _drop_wrong_sign(qp, xk, yb, yr, box, rows, h_lo, h_hi):
            continue
        if blocked and _violation(qp, G, h_lo, h_hi, xk, box, rows) > FEASIBILITY_TOL:
            return _failed(x, box, rows, it, "a violated constraint is dependent")
        xk = np.clip(xk, qp.lb, qp.ub)
        if _violation(qp, G, h_lo, h_hi, xk, np.zeros_like(box), np.zeros_like(rows)) > (
            WORKING_SET_TOL
        ):  # the certificate: every constraint, in the working set or not, holds at xk
            return _failed(x, box, rows, it, "the KKT point violates a working-set constraint")
        return Polished(xk, True, _active_set(box, rows), yb, yr, it)
    return _failed(x, box, rows, limit, f"no KKT point within {limit} solves")


def _guess(
    value: np.ndarray, lo: np.ndarray, hi: np.ndarray, dual: np.ndarray | None, tol: float
) -> np.ndarray:
    """Initial state of each constraint ``lo ≤ value ≤ hi``: free, lower, upper or fixed (within
    ``tol`` relative of a bound, or with a clearly nonzero multiplier ``dual`` of its sign)."""
    slack_lo = -_excess(lo, value, 1.0)
    slack_hi = -_excess(value, hi, 1.0)
    near_lo, near_hi = slack_lo <= tol, slack_hi <= tol
    if dual is not None and dual.shape == value.shape and np.all(np.isfinite(dual)):
        width = hi - lo
        scale = float(np.max(np.abs(dual), initial=0.0))
        strong = np.abs(dual) > 1e-6 * scale  # a clearly nonzero multiplier
        finite = np.isfinite(width)
        near_lo |= strong & finite & (dual < 0) & (value - lo <= 1e-3 * width)
        near_hi |= strong & finite & (dual > 0) & (hi - value <= 1e-3 * width)
    state = np.full(value.shape, _FREE, dtype=np.int8)
    state[near_lo] = _LOWER
    state[near_hi & (~near_lo | (slack_hi < slack_lo))] = _UPPER
    state[lo == hi] = _FIXED
    return state


def _eqp(
    qp: QP,
    G: np.ndarray,
    h_lo: np.ndarray,
    h_hi: np.ndarray,
    box: np.ndarray,
    rows: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    r"""``(x, y_box, y_rows)`` of the QP with the working set as equalities.

    With ``f`` the free variables and ``b`` the bound ones (``x_b`` at their bounds):

    .. math::

        \begin{bmatrix} P_{ff} & G_{Rf}^T \\ G_{Rf} & 0 \end{bmatrix}
        \begin{bmatrix} x_f \\ y_R \end{bmatrix} =
        \begin{bmatrix} -c_f - P_{fb} x_b \\ h_R - G_{Rb} x_b \end{bmatrix},
        \qquad y_b = -(P x + c + G^T y)_b .

    Solved by LU, or by least squares when the matrix is singular (dependent rows, a
    semi-definite ``P``); None when the least-squares residual is not at rounding level.
    """
    P, c = qp.P, qp.c
    n = qp.n
    free = box == _FREE
    bound = ~free
    x = np.zeros(n)
    x[bound] = np.where(box[bound] == _UPPER, qp.ub[bound], qp.lb[bound])
    act = rows != _FREE
    h_act = np.where(rows[act] == _UPPER, h_hi[act], h_lo[act])
    g_act = G[act]
    nf, m = int(free.sum()), int(act.sum())
    kkt = np.zeros((nf + m, nf + m))
    kkt[:nf, :nf] = P[np.ix_(free, free)]
    kkt[nf:, :nf] = g_act[:, free]
    kkt[:nf, nf:] = g_act[:, free].T
    rhs = np.concatenate([-c[free] - P[np.ix_(free, bound)] @ x[bound], h_act - g_act @ x])
    sol = _solve(kkt, rhs)
    if sol is None:
        return None
    x[free] = sol[:nf]
    # an inconsistent working set (a constraint dependent on others with another value) can
    # give a finite LU answer far off its own equalities: refuse it
    gx = g_act @ x
    scale = np.maximum(1.0, np.maximum(np.abs(g_act) @ np.abs(x), np.abs(h_act)))
    if m and not np.all(np.abs(gx - h_act) <= WORKING_SET_TOL * scale):
        return None
    y_rows = np.zeros(G.shape[0])
    y_rows[act] = sol[nf:]
    grad = P @ x + c + G.T @ y_rows
    y_box = np.where(bound, -grad, 0.0)
    return x, y_box, y_rows


def _solve(kkt: np.ndarray, rhs: np.ndarray) -> np.ndarray | None:
    """``kkt⁻¹ rhs`` by LU; by least squares if singular, None if that leaves a residual."""
    if kkt.shape[0] == 0:
        return np.zeros(0)
    with np.errstate(all="ignore"):
        try:
            sol = np.linalg.solve(kkt, rhs)
            if np.all(np.isfinite(sol)):
                return sol
        except np.linalg.LinAlgError:
            pass
        sol = np.linalg.lstsq(kkt, rhs, rcond=None)[0]
    residual = float(np.max(np.abs(kkt @ sol - rhs)))
    scale = float(np.max(np.abs(kkt) @ np.abs(sol) + np.abs(rhs)))
    return sol if np.isfinite(residual) and residual <= 1e-10 * scale else None


def _add_violated(
    qp: QP,
    G: np.ndarray,
    h_lo: np.ndarray,
    h_hi: np.ndarray,
    x: np.ndarray,
    box: np.ndarray,
    rows: np.ndarray,
    blocked: set[tuple[int, int]],
) -> tuple[np.ndarray, int, int] | None:
    """Add the most violated constraint outside the working set and not ``blocked`` (keys
    ``(0, i)`` bound ``i``, ``(1, j)`` row ``j``); returns ``(state, kind, index)`` or None."""
    states = (box, rows)
    worst, pick = FEASIBILITY_TOL, None
    for which, side, violation in _violations(qp, G, h_lo, h_hi, x):
        v = np.where(states[which] == _FREE, violation, -np.inf)
        for i in np.flatnonzero(v > worst):
            if (which, int(i)) not in blocked and v[i] > worst:
                worst, pick = float(v[i]), (which, side, int(i))
    if pick is None:
        return None
    which, side, i = pick
    states[which][i] = side
    return states[which], which, i


def _violations(
    qp: QP, G: np.ndarray, h_lo: np.ndarray, h_hi: np.ndarray, x: np.ndarray
) -> list[tuple[int, int, np.ndarray]]:
    """Relative violation of each side of each constraint at ``x``: ``(kind, side, v)``, kind
    0 for the bounds and 1 for the rows."""
    gx = G @ x
    row_scale = np.maximum(1.0, np.abs(G) @ np.abs(x))
    return [
        (0, _LOWER, _excess(qp.lb, x, 1.0)),
        (0, _UPPER, _excess(x, qp.ub, 1.0)),
        (1, _LOWER, _excess(h_lo, gx, row_scale)),
        (1, _UPPER, _excess(gx, h_hi, row_scale)),
    ]


def _violation(
    qp: QP,
    G: np.ndarray,
    h_lo: np.ndarray,
    h_hi: np.ndarray,
    x: np.ndarray,
    box: np.ndarray,
    rows: np.ndarray,
) -> float:
    """Largest relative violation of a constraint outside the working set."""
    states = (box, rows)
    worst = -np.inf
    for which, _side, v in _violations(qp, G, h_lo, h_hi, x):
        free = states[which] == _FREE
        if free.any():
            worst = max(worst, float(np.max(v[free])))
    return worst


def _excess(a: np.ndarray, b: np.ndarray, scale: float | np.ndarray) -> np.ndarray:
    """``(a − b) / max(scale, |a|, |b|)``, ``−inf`` where ``a`` or ``b`` is infinite (a bound
    that cannot be reached)."""
    finite = np.isfinite(a) & np.isfinite(b)
    a0, b0 = np.where(finite, a, 0.0), np.where(finite, b, 0.0)
    rel = (a0 - b0) / np.maximum(np.maximum(scale, np.abs(a0)), np.abs(b0))
    return np.where(finite, rel, -np.inf)


def _drop_wrong_sign(
    qp: QP,
    x: np.ndarray,
    y_box: np.ndarray,
    y_rows: np.ndarray,
    box: np.ndarray,
    rows: np.ndarray,
    h_lo: np.ndarray,
    h_hi: np.ndarray,
) -> bool:
    """Free the constraint whose multiplier has the most wrong sign, or move it to its other
    side if that is within :data:`GUESS_TOL` (a near-equality band such as the strict stage
    2's ``|J v − J v₁| ≤ δ``); False if no multiplier has the wrong sign."""
    scale = float(np.max(np.abs(qp.P) @ np.abs(x) + np.abs(qp.c), initial=0.0))
    tol = DUAL_TOL * max(scale, 1e-300)
    worst, pick = tol, None
    for state, y in ((box, y_box), (rows, y_rows)):
        wrong = np.where(state == _LOWER, y, np.where(state == _UPPER, -y, -np.inf))
        if wrong.size and np.max(wrong) > worst:
            worst, pick = float(np.max(wrong)), (state, int(np.argmax(wrong)))
    if pick is None:
        return False
    state, i = pick
    lo, hi = (qp.lb, qp.ub) if state is box else (h_lo, h_hi)
    narrow = hi[i] - lo[i] <= GUESS_TOL * max(1.0, abs(lo[i]), abs(hi[i]))
    state[i] = -state[i] if narrow else _FREE
    return True


def _active_set(box: np.ndarray, rows: np.ndarray) -> ActiveSet:
    fixed_box, fixed_rows = box == _FIXED, rows == _FIXED
    return ActiveSet(
        (box == _LOWER) | fixed_box,
        (box == _UPPER) | fixed_box,
        (rows == _LOWER) | fixed_rows,
        (rows == _UPPER) | fixed_rows,
    )


def _failed(x: np.ndarray, box: np.ndarray, rows: np.ndarray, it: int, why: str) -> Polished:
    return Polished(
        x, False, _active_set(box, rows), np.zeros(box.shape), np.zeros(rows.shape), it, why
    )
