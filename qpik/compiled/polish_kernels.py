r"""The active-set polish of :mod:`qpik.solvers.refine`, written once (compiled and plain).

The method (the guess, the primal–dual corrections, the restarts, the certificate) is described
in :mod:`qpik.solvers.refine`; these are its kernels, in scalar loops over caller-owned or
once-allocated arrays, so that one source runs compiled (numba) and as plain Python
(:func:`plain_run`). :func:`qpik.solvers.polish` calls :func:`polish_kernel` (compiled when numba
is installed); the compiled osqp and proxqp adapters call :func:`box_polish_kernel` on their
buffers.

Constraints are numbered together: ``0 … n−1`` the bounds ``lb ≤ x ≤ ub``, ``n … n+p−1`` the rows
``h_lo ≤ G x ≤ h``; ``state`` (n+p,) int8 holds each one's place in the working set
(:data:`FREE`, :data:`LOWER`, :data:`UPPER`, :data:`FIXED`). The working sets met in an attempt
are kept as the rows of an int8 array (a set met twice is a cycle).

The equality-constrained QP on a working set is one KKT solve (:func:`eqp`), by LU
with partial pivoting, or, when a pivot is exactly zero or the answer is not finite, by the
minimum-norm least-squares solution from a one-sided Jacobi SVD (singular values below
``k ε σ_max`` dropped, ``k`` the system's size, as ``numpy.linalg.lstsq``'s default).
"""

from __future__ import annotations

import functools
import sys
import warnings
from types import SimpleNamespace
from typing import Any

import numpy as np

from . import linalg
from .jit import HAVE_NUMBA, jit, plain_namespace
from .linalg import lstsq_min_norm, lu_solve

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
#: a least-squares KKT solution is kept if its residual is below this times ``|K||s| + |r|``
LSQ_RESIDUAL_TOL = 1e-10
#: the restarts: guess tolerance of each attempt (the first also uses the multipliers)
ATTEMPT_TOLS = (GUESS_TOL, 1e-9, -1.0)

# the place of a constraint in the working set
FREE, LOWER, UPPER, FIXED = 0, -1, 1, 2
# outcomes of polish_kernel (index into MESSAGES)
POLISHED, CYCLES, NO_SOLUTION, DEPENDENT, OFF_CONSTRAINTS, NO_KKT_POINT = 0, 1, 2, 3, 4, 5
MESSAGES = (
    "",
    "the active set cycles",
    "the KKT system has no solution",
    "a violated constraint is dependent",
    "the KKT point violates a working-set constraint",
    "no KKT point within {limit} solves",
)


# --------------------------------------------------------------------------- scalar pieces
@jit()
def excess(a, b, scale):
    """``(a − b) / max(scale, |a|, |b|)``, ``−inf`` if ``a`` or ``b`` is infinite (a bound that
    cannot be reached)."""
    if not (np.isfinite(a) and np.isfinite(b)):
        return -np.inf
    return (a - b) / max(max(scale, abs(a)), abs(b))


@jit()
def constraint_values(G, x, val, vscale):
    """``val`` (n+p,) ``= [x; G x]`` and ``vscale`` ``= [1; max(1, |G||x|)]``, the scale of each
    constraint's relative violation."""
    n = x.shape[0]
    for i in range(n):
        val[i] = x[i]
        vscale[i] = 1.0
    for j in range(G.shape[0]):
        s, a = 0.0, 0.0
        for i in range(n):
            s += G[j, i] * x[i]
            a += abs(G[j, i]) * abs(x[i])
        val[n + j] = s
        vscale[n + j] = max(1.0, a)


@jit()
def guess(value, lo, hi, dual, tol, state):
    """Initial place of each constraint ``lo ≤ value ≤ hi`` (one group: the bounds or the
    rows): :data:`LOWER`/:data:`UPPER` within ``tol`` relative of that bound, or with a clearly
    nonzero multiplier ``dual`` of its sign (``|y| > 10⁻⁶ max|y|``, the point within ``10⁻³`` of
    the width from it); :data:`FIXED` where ``lo = hi``. ``dual`` is used only if it has the
    group's length and is finite."""
    m = value.shape[0]
    use = dual.shape[0] == m
    scale = 0.0
    for i in range(dual.shape[0]):
        if not np.isfinite(dual[i]):
            use = False
        scale = max(scale, abs(dual[i]))
    for i in range(m):
        slack_lo = -excess(lo[i], value[i], 1.0)
        slack_hi = -excess(value[i], hi[i], 1.0)
        near_lo = slack_lo <= tol
        near_hi = slack_hi <= tol
        if use:
            width = hi[i] - lo[i]
            d = dual[i]
            if abs(d) > 1e-6 * scale and np.isfinite(width):
                if d < 0.0 and value[i] - lo[i] <= 1e-3 * width:
                    near_lo = True
                if d > 0.0 and hi[i] - value[i] <= 1e-3 * width:
                    near_hi = True
        s = FREE
        if near_lo:
            s = LOWER
        if near_hi and (not near_lo or slack_hi < slack_lo):
            s = UPPER
        if lo[i] == hi[i]:
            s = FIXED
        state[i] = s


@jit()
def violation(val, vscale, lo, hi, state, outside_only):
    """Largest relative violation of a constraint (outside the working set if
    ``outside_only``); ``−inf`` if there is none to check."""
    worst = -np.inf
    for i in range(val.shape[0]):
        if outside_only and state[i] != FREE:
            continue
        worst = max(worst, excess(lo[i], val[i], vscale[i]))
        worst = max(worst, excess(val[i], hi[i], vscale[i]))
    return worst


@jit()
def add_violated(val, vscale, lo, hi, state, blocked, n):
    """Put the most violated constraint outside the working set and not ``blocked`` at the
    violated side; its index, or −1 if none is violated by more than :data:`FEASIBILITY_TOL`
    (ties: the bounds' lower sides, their upper sides, then the rows' likewise)."""
    worst, pick, side = FEASIBILITY_TOL, -1, FREE
    total = val.shape[0]
    for group in range(2):
        start, stop = (0, n) if group == 0 else (n, total)
        for s in (LOWER, UPPER):
            for i in range(start, stop):
                if state[i] != FREE or blocked[i] != 0:
                    continue
                if s == LOWER:
                    v = excess(lo[i], val[i], vscale[i])
                else:
                    v = excess(val[i], hi[i], vscale[i])
                if v > worst:
                    worst, pick, side = v, i, s
    if pick >= 0:
        state[pick] = side
    return pick


@jit()
def drop_wrong_sign(P, c, x, y, lo, hi, state):
    """Free the constraint whose multiplier ``y`` (n+p,) has the most wrong sign (beyond
    :data:`DUAL_TOL` times ``max |P||x| + |c|``), or move it to its other side if both are
    finite and within :data:`GUESS_TOL` (a near-equality band such as the strict stage 2's
    ``|J v − J v₁| ≤ δ``); False if no multiplier has the wrong sign."""
    n = x.shape[0]
    scale = 0.0
    for i in range(n):
        s = 0.0
        for k in range(n):
            s += abs(P[i, k]) * abs(x[k])
        scale = max(scale, s + abs(c[i]))
    worst, pick = DUAL_TOL * max(scale, 1e-300), -1
    for i in range(state.shape[0]):
        if state[i] == LOWER:
            wrong = y[i]
        elif state[i] == UPPER:
            wrong = -y[i]
        else:
            continue
        if wrong > worst:
            worst, pick = wrong, i
    if pick < 0:
        return False
    a, b = lo[pick], hi[pick]
    narrow = (
        np.isfinite(a) and np.isfinite(b) and b - a <= GUESS_TOL * max(max(1.0, abs(a)), abs(b))
    )
    state[pick] = -state[pick] if narrow else FREE
    return True


@jit()
def kkt_solve(K, r, k, A, U, V, w, s):
    """``s[:k] = K⁻¹ r`` by :func:`lu_solve`; by :func:`lstsq_min_norm` if that fails, kept
    only if the residual is below :data:`LSQ_RESIDUAL_TOL` times ``max(|K||s| + |r|)``."""
    for i in range(k):
        s[i] = r[i]
        for j in range(k):
            A[i, j] = K[i, j]
    if lu_solve(A, s, k):
        return True
    lstsq_min_norm(K, r, k, U, V, w, s)
    residual, scale = 0.0, 0.0
    for i in range(k):
        e, a = -r[i], abs(r[i])
        for j in range(k):
            e += K[i, j] * s[j]
            a += abs(K[i, j]) * abs(s[j])
        residual = max(residual, abs(e))
        scale = max(scale, a)
        if not np.isfinite(e):
            return False
    return residual <= LSQ_RESIDUAL_TOL * scale


@jit()
def eqp(P, c, G, lo, hi, state, x, y, K, r, A, U, V, w, s, idx):
    r"""``x`` (n,) and ``y`` (n+p,) of the QP with the working set as equalities, or False.

    With ``f`` the free variables and ``b`` the bound ones (``x_b`` at their bounds), ``R`` the
    rows in the working set:

    .. math::

        \begin{bmatrix} P_{ff} & G_{Rf}^T \\ G_{Rf} & 0 \end{bmatrix}
        \begin{bmatrix} x_f \\ y_R \end{bmatrix} =
        \begin{bmatrix} -c_f - P_{fb} x_b \\ h_R - G_{Rb} x_b \end{bmatrix},
        \qquad y_b = -(P x + c + G^T y)_b .

    False when :func:`kkt_solve` fails, or when a row of ``R`` is off by more than
    :data:`WORKING_SET_TOL` times ``max(1, |G||x|, |h|)`` (an inconsistent working set can give
    a finite LU answer far off its own equalities). ``K`` … ``idx`` are scratch.
    """
    n, p = x.shape[0], G.shape[0]
    nf = 0
    for i in range(n):
        if state[i] == FREE:
            idx[nf] = i
            nf += 1
            x[i] = 0.0
        else:
            x[i] = hi[i] if state[i] == UPPER else lo[i]
    k = nf
    for j in range(p):
        if state[n + j] != FREE:
            idx[k] = j
            k += 1
    for a in range(nf):
        fa = idx[a]
        t = 0.0
        for i in range(n):
            if state[i] != FREE:
                t += P[fa, i] * x[i]
        r[a] = -c[fa] - t
        for b in range(nf):
            K[a, b] = P[fa, idx[b]]
    for a in range(nf, k):
        j = idx[a]
        h = hi[n + j] if state[n + j] == UPPER else lo[n + j]
        t = 0.0
        for i in range(n):
            if state[i] != FREE:
                t += G[j, i] * x[i]
        r[a] = h - t
        for b in range(nf):
            K[a, b] = G[j, idx[b]]
            K[b, a] = G[j, idx[b]]
        for b in range(nf, k):
            K[a, b] = 0.0
    if k > 0 and not kkt_solve(K, r, k, A, U, V, w, s):
        return False
    for a in range(nf):
        x[idx[a]] = s[a]
    for a in range(nf, k):  # the working-set rows hold at x
        j = idx[a]
        h = hi[n + j] if state[n + j] == UPPER else lo[n + j]
        gx, size = 0.0, 0.0
        for i in range(n):
            gx += G[j, i] * x[i]
            size += abs(G[j, i]) * abs(x[i])
        if not abs(gx - h) <= WORKING_SET_TOL * max(max(1.0, size), abs(h)):
            return False
    for j in range(p):
        y[n + j] = 0.0
    for a in range(nf, k):
        y[n + idx[a]] = s[a]
    for i in range(n):
        if state[i] == FREE:
            y[i] = 0.0
            continue
        px, gy = 0.0, 0.0
        for col in range(n):
            px += P[i, col] * x[col]
        for j in range(p):
            gy += G[j, i] * y[n + j]
        y[i] = -(px + c[i] + gy)
    return True


# --------------------------------------------------------------------------- the method
@jit()
def active_set_method(P, c, G, lo, hi, state, limit, vec, mat, idx, seen, blocked, x_out, y_out):
    """Correct the working set ``state`` (n+p,) until the KKT point is found (module doc of
    :mod:`qpik.solvers.refine`); returns ``(outcome, KKT solves)``.

    On success ``x_out`` (n,) is the polished point and ``y_out`` (n+p,) its multipliers. A
    constraint whose addition makes the equality system inconsistent is put back and blocked.
    Scratch: ``vec`` (9, n+p), ``mat`` (4, n+p, n+p), ``idx`` int64 (n+p,), ``seen`` int8
    (≥ limit, n+p) (the working sets met), ``blocked`` int8 (n+p,).
    """
    n = x_out.shape[0]
    total = state.shape[0]
    sx, sy, tx, ty, val, vscale = vec[0, :n], vec[1], vec[2, :n], vec[3], vec[4], vec[5]
    r, w, s = vec[6], vec[7], vec[8]
    K, A, U, V = mat[0], mat[1], mat[2], mat[3]
    for i in range(total):
        blocked[i] = 0
    n_blocked, count, last, have = 0, 0, -1, False
    for it in range(1, limit + 1):
        for e in range(count):  # a working set met before: a cycle
            same = True
            for i in range(total):
                if seen[e, i] != state[i]:
                    same = False
                    break
            if same:
                return CYCLES, it - 1
        for i in range(total):
            seen[count, i] = state[i]
        count += 1
        if eqp(P, c, G, lo, hi, state, tx, ty, K, r, A, U, V, w, s, idx):
            for i in range(n):
                sx[i] = tx[i]
            for i in range(total):
                sy[i] = ty[i]
            have = True
        else:
            if last < 0 or not have:
                return NO_SOLUTION, it
            state[last] = FREE  # the last addition made the set inconsistent: block it
            blocked[last] = 1
            n_blocked += 1
            last = -1
            count -= 1
        constraint_values(G, sx, val, vscale)
        added = add_violated(val, vscale, lo, hi, state, blocked, n)
        if added >= 0:
            last = added
            continue
        last = -1
        if drop_wrong_sign(P, c, sx, sy, lo, hi, state):
            continue
        if n_blocked > 0 and violation(val, vscale, lo, hi, state, True) > FEASIBILITY_TOL:
            return DEPENDENT, it
        for i in range(n):
            x_out[i] = min(max(sx[i], lo[i]), hi[i])
        constraint_values(G, x_out, val, vscale)
        if violation(val, vscale, lo, hi, state, False) > WORKING_SET_TOL:
            return OFF_CONSTRAINTS, it  # the certificate: every constraint holds at x_out
        for i in range(total):
            y_out[i] = sy[i]
        return POLISHED, it
    return NO_KKT_POINT, limit


@jit()
def polish_kernel(
    P, c, lb, ub, G, h_lo, h_hi, x, y_box, y_rows, limit, x_out, y_out, state_out, info
):
    """The polish of :func:`qpik.solvers.polish`: an outcome code (:data:`POLISHED` or the
    first attempt's failure, :data:`MESSAGES`), ``info[0]`` the KKT solves of the attempt.

    ``P`` (n, n), ``c``, ``lb``, ``ub`` (n,), ``G`` (p, n), ``h_lo``, ``h_hi`` (p,) (±inf
    where a side is absent), ``x`` (n,) the solver's point, ``y_box`` (n,) and ``y_rows`` (p,)
    its multipliers (qpsolvers' signs; length 0 or not finite: not used), ``limit`` the
    largest number of KKT solves per attempt. Attempts: the guess within
    :data:`ATTEMPT_TOLS` of each bound (the first with the multipliers). Fills ``x_out`` (n,),
    ``y_out`` (n+p,) (bounds then rows) and ``state_out`` (n+p,) int8: the polished point, its
    multipliers and working set on success; else ``x``, zeros and the first attempt's last
    working set.
    """
    n, p = x.shape[0], G.shape[0]
    total = n + p
    lo, hi = np.empty(total), np.empty(total)
    for i in range(n):
        lo[i], hi[i] = lb[i], ub[i]
    for j in range(p):
        lo[n + j], hi[n + j] = h_lo[j], h_hi[j]
    vec = np.empty((9, total))
    mat = np.empty((4, total, total))
    idx = np.empty(total, dtype=np.int64)
    seen = np.empty((max(limit, 1), total), dtype=np.int8)
    blocked = np.empty(total, dtype=np.int8)
    state = np.empty(total, dtype=np.int8)
    val, vscale = vec[4], vec[5]
    first, first_it = -1, 0
    for attempt in range(len(ATTEMPT_TOLS)):
        tol = ATTEMPT_TOLS[attempt]
        constraint_values(G, x, val, vscale)
        duals = attempt == 0
        guess(val[:n], lb, ub, y_box if duals else y_box[:0], tol, state[:n])
        guess(val[n:], h_lo, h_hi, y_rows if duals else y_rows[:0], tol, state[n:])
        code, it = active_set_method(
            P, c, G, lo, hi, state, limit, vec, mat, idx, seen, blocked, x_out, y_out
        )
        if code == POLISHED:
            for i in range(total):
                state_out[i] = state[i]
            info[0] = it
            return POLISHED
        if first < 0:
            first, first_it = code, it
            for i in range(total):
                state_out[i] = state[i]
    for i in range(n):
        x_out[i] = x[i]
    for i in range(total):
        y_out[i] = 0.0
    info[0] = first_it
    return first


@functools.cache
def plain_run() -> SimpleNamespace:
    """This module's kernels as plain Python (the compiled run, uncompiled)."""
    return plain_namespace([sys.modules[__name__], linalg])


@functools.cache
def polish_runner() -> Any:
    """:func:`polish_kernel` as it runs here: compiled if numba is installed and compiles it
    (tried once, on a one-variable QP, with the argument types :func:`qpik.solvers.polish`
    passes), else its plain run (with a ``RuntimeWarning`` if compiling failed)."""
    if HAVE_NUMBA:
        one, none = np.ones(1), np.zeros(0)
        out = (np.empty(1), np.empty(1), np.empty(1, dtype=np.int8), np.zeros(1, dtype=np.int64))
        try:
            P, G = np.ones((1, 1)), np.zeros((0, 1))
            polish_kernel(P, one, -one, one, G, none, none, one, none, none, 4, *out)
            return polish_kernel
        except Exception as exc:  # an untested numba/LLVM: the same source, uncompiled
            warnings.warn(
                f"the polish runs as plain Python: {type(exc).__name__}: {exc}",
                RuntimeWarning,
                stacklevel=2,
            )
    return plain_run().polish_kernel
