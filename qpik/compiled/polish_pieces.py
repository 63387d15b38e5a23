r"""The pieces of the active-set polish (:mod:`qpik.compiled.polish_kernels`): its tolerances,
the working-set moves and the KKT solve, in scalar loops over caller-owned arrays (one source,
compiled and plain).

Constraints are numbered together: ``0 … n−1`` the bounds ``lb ≤ x ≤ ub``, ``n … n+p−1`` the rows
``h_lo ≤ G x ≤ h``; ``state`` (n+p,) int8 holds each one's place in the working set
(:data:`FREE`, :data:`LOWER`, :data:`UPPER`, :data:`FIXED`).

The equality-constrained QP on a working set is one KKT solve (:func:`eqp`), by LU
with partial pivoting, or, when a pivot is exactly zero or the answer is not finite, by the
minimum-norm least-squares solution from a one-sided Jacobi SVD (singular values below
``k ε σ_max`` dropped, ``k`` the system's size, as ``numpy.linalg.lstsq``'s default).
"""

from __future__ import annotations

import numpy as np

from .jit import jit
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
